"""What every estimator publishes: its labels, its columns, and how an estimate fills them.

One interface for the master (a row per sample) and for batched replays (whole
trajectories), so that no consumer needs to know which kind of estimator it holds.

Columns, for an estimator called ``NAME`` with members ``NAME.NEKF1`` ... (a single
NEKF has no member columns: it is its own only member)::

    NAME.w1  NAME.w2  NAME.ms  NAME.mL  NAME.T2                        (the fused estimate)
    NAME.NEKFi.w1 ... NAME.NEKFi.T2  NAME.NEKFi.weight  NAME.NEKFi.score   (each member)

With change detection (an estimator's ``changes``) a last column ``NAME.change`` is 1 at the
samples that detected a change of the load (:mod:`estimators.changes`), -1 at those that
re-opened the covariance of 1/T2 for a small change not called, else 0.

Every ``T2`` column is a load time constant in seconds: the fused one is Eq. (14)
applied to T2, a member's is ``1/x[4]`` of that member. With the shaft identified
(``identify: [T2, Tc]``) a ``Tc`` column (s) follows every ``T2`` column: a member's is
``(1/T1 + x[4])/x[5]``, the fused one Eq. (14) applied to Tc. With the motor identified
(``identify: [T1, T2]``, ``[T1, T2, Tc]``) a ``T1`` column (s) follows those: a member's is
``1/x[-1]``, the fused one Eq. (14) applied to T1 (and the ``1/T1`` in Tc is the state's).
"""

from __future__ import annotations

import numpy as np

from .changes import change_flags
from .results import Estimate, Trajectory
from .two_mass_model import INV_T2, PSI

ESTIMATE_FIELDS = ("w1", "w2", "ms", "mL", "T2")
MEMBER_FIELDS = ("w1", "w2", "ms", "mL", "T2", "weight", "score")


def identified_fields(identify) -> tuple[str, ...]:
    """The identified parameters' fields besides T2, in the order of the state: ``Tc`` (psi),
    then ``T1`` (1/T1)."""
    return tuple(f for f in ("Tc", "T1") if f in identify)


def estimate_fields(identify) -> tuple[str, ...]:
    """The fused estimate's fields for ``identify`` (``FilterConfig.identify``):
    :data:`ESTIMATE_FIELDS`, with ``Tc`` and ``T1`` after ``T2`` where they are identified."""
    return ESTIMATE_FIELDS + identified_fields(identify)


def member_fields(identify) -> tuple[str, ...]:
    """A member's fields: :data:`MEMBER_FIELDS`, with ``Tc`` and ``T1`` after ``T2`` where they are
    identified."""
    return MEMBER_FIELDS[:5] + identified_fields(identify) + MEMBER_FIELDS[5:]


def parameter_values(x: np.ndarray, identify, T1: float) -> list[np.ndarray]:
    """The values of :func:`identified_fields` at states ``x`` ``(..., s)``, ``T1`` the assumed
    one (where the state has no 1/T1): ``Tc = (1/T1 + x[4])/x[5]``, ``T1 = 1/x[-1]``."""
    inverse_T1 = x[..., -1] if "T1" in identify else 1.0 / T1
    values = [(inverse_T1 + x[..., INV_T2]) / x[..., PSI]] if "Tc" in identify else []
    return values + ([1.0 / x[..., -1]] if "T1" in identify else [])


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

    The same bound holds for any parameter fused by Eq. (14), the shaft's Tc of a joint
    identification with each member's :func:`shaft_std`.
    """
    member_std, weights = (np.asarray(a, dtype=float) for a in (member_std, weights))
    return float(weights @ member_std)


def shaft_std(T1: float, parameters: np.ndarray, block: np.ndarray) -> np.ndarray:
    """Each member's standard deviation of ``Tc = (1/T1 + theta)/psi`` (s) by the delta method
    on the posterior covariance ``block`` ``(n, k, k)`` of ``parameters`` ``(n, k)``, the
    state's ``[theta, psi]`` (``theta = 1/T2``, T1 the assumed one) or, with the motor
    identified, ``[theta, psi, eta]`` (``eta = 1/T1``): ``var(Tc) = g C g^T`` with
    ``g = [1/psi, -(1/T1 + theta)/psi^2 (, 1/psi)]``.

    A multiple-model estimator passes ``P(k+1|k) - Q`` there: the rows of the transition's
    Jacobian for those states are unit rows (random walks), so the prediction adds
    exactly ``Q`` to the posterior ``P(k|k)`` in that block."""
    theta, psi = parameters[:, 0], parameters[:, 1]
    motor = parameters.shape[1] == 3
    inverse_T1 = parameters[:, 2] if motor else 1.0 / T1
    g = [1.0 / psi, -(inverse_T1 + theta) / psi**2] + ([1.0 / psi] if motor else [])
    g = np.stack(g, axis=-1)
    return np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", g, block, g), 0.0))


class Reporting:
    """Mixin of the estimators: ``name`` and ``member_labels`` make the columns (and
    ``identified``: whether Tc and T1 columns follow every T2 column)."""

    name: str

    @property
    def identified(self) -> tuple[str, ...]:
        """What the estimator identifies: ``("T2",)``, with ``"T1"`` and ``"Tc"`` where it
        identifies them too (``FilterConfig.identify``)."""
        return self.config.identify

    @property
    def joint(self) -> bool:
        """Whether the estimator identifies the shaft (Tc) as well as T2."""
        return "Tc" in self.identified

    @property
    def assumed_T1(self) -> float:
        """The motor time constant of the filters' model (s), where the state has no 1/T1:
        ``Tc = (1/T1 + x[4])/x[5]``; where it has, 1/T1's initial value."""
        return self.config.T1

    @property
    def member_labels(self) -> list[str]:
        """The labels of the members reported beside the fused estimate."""
        raise NotImplementedError

    @property
    def labels(self) -> list[str]:
        """Every label whose five estimates are scored: the fused estimate, then the members."""
        return [self.name, *self.member_labels]

    @property
    def detects_changes(self) -> bool:
        """Whether the estimator detects changes of the load (then a ``.change`` column follows)."""
        return False

    @property
    def columns(self) -> list[str]:
        identify = self.identified
        fused = [f"{self.name}.{f}" for f in estimate_fields(identify)]
        change = [f"{self.name}.change"] if self.detects_changes else []
        return fused + [f"{m}.{f}" for m in self.member_labels for f in member_fields(identify)] + change

    def write_row(self, estimate: Estimate, out: np.ndarray) -> None:
        """Write ``estimate`` into ``out``, a float view of ``len(self.columns)`` values (the
        arithmetic of the kernel's ``mnekf_columns``)."""
        identify, T1 = self.identified, self.assumed_T1
        extra = len(identified_fields(identify))
        out[0:4] = estimate.x[:4]
        out[4] = estimate.T2
        out[5:5 + extra] = parameter_values(estimate.x, identify, T1)
        fused, width = 5 + extra, len(member_fields(identify))
        for m in range(len(self.member_labels)):
            start = fused + m * width
            member = estimate.members[m]
            out[start:start + 4] = member[:4]
            out[start + 4] = 1.0 / member[INV_T2]
            out[start + 5:start + 5 + extra] = parameter_values(member, identify, T1)
            out[start + 5 + extra] = estimate.weights[m]
            out[start + 6 + extra] = estimate.scores[m]
        if self.detects_changes:
            out[-1] = self.change_flag

    @property
    def change_flag(self) -> float:
        """The last sample's ``.change``: 1 a detected change, -1 a re-opening for a small
        change (:func:`estimators.changes.change_flags`), else 0 (also without detection)."""
        return 0.0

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

    def member_Tc_std(self) -> np.ndarray | None:
        """Each member's standard deviation of Tc (s) at the last sample, ``(n,)``, from its
        posterior covariance of ``[1/T2, psi]`` (:func:`shaft_std`); ``None`` unless the
        estimator identifies the shaft and publishes its covariance."""
        return None

    def member_T1_std(self) -> np.ndarray | None:
        """Each member's standard deviation of T1 (s) at the last sample, ``(n,)``, by the delta
        method on its posterior variance of ``eta = 1/T1``: ``sqrt(P[eta, eta]) / eta**2``;
        ``None`` unless the estimator identifies T1 and publishes its covariance."""
        return None

    def held_members(self) -> list[str]:
        """The members whose weight the last sample held at zero, left behind by the data
        (:class:`~estimators.mnekf.LostMembers`); none for an estimator without the rule."""
        return []

    def innovation_test(self):
        """The :class:`~estimators.consistency.InnovationTest` of the online run so far (the
        second half of it), or ``None``: too short a run, or an estimator that does not
        publish its innovation variances (an estimator FMU)."""
        return None

    def innovation_untested(self) -> str | None:
        """Why :meth:`innovation_test` is ``None`` where the estimator makes the test (a
        phrase: too short a run, or every window left out), else ``None``."""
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

    def input_search(self) -> dict | None:
        """What the data chose of the torque the filters take (:class:`~estimators.InputSearch`:
        a delay, a current loop), or None where they were declared."""
        return None

    def shaft_check(self) -> dict | None:
        """What the data said of the shaft the filters were given (:class:`~estimators.ShaftCheck`:
        copies on a softer and a stiffer one), or None where nobody asked."""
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
        identify, T1 = self.identified, self.assumed_T1
        out = {f"{self.name}.{f}": x[..., i] for i, f in enumerate(ESTIMATE_FIELDS[:4])}
        out[f"{self.name}.T2"] = T2
        out.update(zip((f"{self.name}.{f}" for f in identified_fields(identify)), parameter_values(x, identify, T1)))
        weights, scores = pick(trajectory.weights), pick(trajectory.scores)
        for m, label in enumerate(self.member_labels):
            for i, f in enumerate(ESTIMATE_FIELDS[:4]):
                out[f"{label}.{f}"] = members[..., m, i]
            out[f"{label}.T2"] = 1.0 / members[..., m, INV_T2]
            out.update(zip((f"{label}.{f}" for f in identified_fields(identify)),
                           parameter_values(members[..., m, :], identify, T1)))
            out[f"{label}.weight"] = weights[..., m]
            out[f"{label}.score"] = scores[..., m]
        if self.detects_changes:
            out[f"{self.name}.change"] = change_flags(pick(trajectory.changes))
        return out
