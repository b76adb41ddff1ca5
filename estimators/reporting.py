"""What every estimator publishes: its labels, its columns, and how an estimate fills them.

One interface for the master (a row per sample) and for batched replays (whole
trajectories), so that no consumer needs to know which kind of estimator it holds.

Columns, for an estimator called ``NAME`` with members ``NAME.NEKF1`` ... (a single
NEKF has no member columns: it is its own only member)::

    NAME.w1  NAME.w2  NAME.ms  NAME.mL  NAME.T2                        (the fused estimate)
    NAME.NEKFi.w1 ... NAME.NEKFi.T2  NAME.NEKFi.weight  NAME.NEKFi.score   (each member)

Every ``T2`` column is a load time constant in seconds: the fused one is Eq. (14)
applied to T2, a member's is ``1/x[4]`` of that member.
"""

from __future__ import annotations

import numpy as np

from .results import Estimate, Trajectory
from .two_mass_model import INV_T2

ESTIMATE_FIELDS = ("w1", "w2", "ms", "mL", "T2")
MEMBER_FIELDS = ("w1", "w2", "ms", "mL", "T2", "weight", "score")


def fused_T2_std(member_std: np.ndarray, weights: np.ndarray) -> float:
    """The standard deviation of the fused T2 of Eq. (14), ``T2_M = sum_i a_i T2_i``.

    With the weights ``a_i`` taken as given (they sum to 1) and member errors
    ``d_i = T2_i - T2`` of standard deviations ``s_i`` (each member's own, by the delta
    method on its posterior covariance of 1/T2), ``var(sum_i a_i d_i) =
    sum_ij a_i a_j rho_ij s_i s_j`` with correlations ``|rho_ij| <= 1``, so that
    (Cauchy-Schwarz)

        std(T2_M) <= sum_i a_i s_i,

    with equality when the members' errors are fully correlated. Members that saw the same
    data and converged to one value are (their errors come from the same noise and the same
    load changes), so the bound is the figure, not a worst case. Their disagreement is not a
    variance of the fused estimate but a sign that they have not converged: the trust check
    "members disagree" says so instead of widening the band.
    """
    member_std, weights = (np.asarray(a, dtype=float) for a in (member_std, weights))
    return float(weights @ member_std)


class Reporting:
    """Mixin of the estimators: ``name`` and ``member_labels`` make the columns."""

    name: str

    @property
    def member_labels(self) -> list[str]:
        """The labels of the members reported beside the fused estimate."""
        raise NotImplementedError

    @property
    def labels(self) -> list[str]:
        """Every label whose five estimates are scored: the fused estimate, then the members."""
        return [self.name, *self.member_labels]

    @property
    def columns(self) -> list[str]:
        fused = [f"{self.name}.{f}" for f in ESTIMATE_FIELDS]
        return fused + [f"{m}.{f}" for m in self.member_labels for f in MEMBER_FIELDS]

    def write_row(self, estimate: Estimate, out: np.ndarray) -> None:
        """Write ``estimate`` into ``out``, a float view of ``len(self.columns)`` values."""
        out[0:4] = estimate.x[:4]
        out[4] = estimate.T2
        for m in range(len(self.member_labels)):
            start = 5 + m * len(MEMBER_FIELDS)
            out[start:start + 4] = estimate.members[m, :4]
            out[start + 4] = 1.0 / estimate.members[m, INV_T2]
            out[start + 5] = estimate.weights[m]
            out[start + 6] = estimate.scores[m]

    def step_into(self, u: float, y: float, out: np.ndarray) -> None:
        """:meth:`step` with ``u``, ``y``, its estimate written into ``out`` (see :meth:`write_row`)."""
        self.write_row(self.step(u, y), out)

    def member_T2_std(self) -> np.ndarray | None:
        """Each member's standard deviation of T2 (s) at the last sample, ``(n,)`` (a single
        NEKF: one value), from its own posterior covariance ``P(k|k)``, the one that goes with
        the estimate ``x(k|k)`` reported; ``None`` for an estimator that does not publish its
        covariance (an estimator FMU).

        By the delta method on the state ``x4 = 1/T2``: ``sigma(T2) = sqrt(P44) / x4**2``.
        """
        return None

    def innovation_test(self):
        """The :class:`~estimators.consistency.InnovationTest` of the online run so far (the
        second half of it), or ``None``: too short a run, or an estimator that does not
        publish its innovation variances (an estimator FMU)."""
        return None

    def information_left(self) -> np.ndarray | None:
        """Each member's variance of ``1/T2`` after the last step as a fraction of its
        initial variance ``P0[4, 4]``, ``(n,)``; ``None`` for an estimator that does not
        publish its covariance.

        The data have determined T2 only where this fell far below 1: a filter that saw no
        speed change under torque keeps its prior (plus the random walk ``Q[4, 4]`` t), and
        then reports its initial guess, whatever its fused point estimate looks like.
        """
        return None

    def close(self) -> None:
        """Release what the estimator holds outside Python's memory (nothing, here)."""

    def row_writer(self, out: np.ndarray):
        """A function ``(u, y)`` that steps and writes the estimate into ``out``, the
        caller's buffer for this estimator's columns (kept for the whole run, so a native
        estimator binds it once)."""
        return lambda u, y: self.step_into(u, y, out)

    def trajectory_columns(self, trajectory: Trajectory, run: int | None = None) -> dict[str, np.ndarray]:
        """The estimated columns of a replay (of run ``run`` of a batched one): name -> array,
        ``(N,)``; of a batched replay with ``run=None``, ``(N, R)``: every run at once."""
        pick = (lambda a: a) if run is None else (lambda a: a[:, run])
        x, T2, members = pick(trajectory.x), pick(trajectory.T2), pick(trajectory.members)
        out = {f"{self.name}.{f}": x[..., i] for i, f in enumerate(ESTIMATE_FIELDS[:4])}
        out[f"{self.name}.T2"] = T2
        weights, scores = pick(trajectory.weights), pick(trajectory.scores)
        for m, label in enumerate(self.member_labels):
            for i, f in enumerate(ESTIMATE_FIELDS[:4]):
                out[f"{label}.{f}"] = members[..., m, i]
            out[f"{label}.T2"] = 1.0 / members[..., m, INV_T2]
            out[f"{label}.weight"] = weights[..., m]
            out[f"{label}.score"] = scores[..., m]
        return out
