"""The multi-layer nonlinear extended Kalman filter, MNEKF (paper Section 4, Eq. 11-14).

First layer: ``n`` NEKFs identical but for their initial ``1/T2`` (a
:class:`~estimators.bank.FilterBank`). Second layer, per sample ``k``:

accumulated error, Eq. (11): a first-order leaky integral of the absolute speed error of
each member, with learning coefficient gamma and forgetting coefficient beta::

    d Delta_n / dt = gamma * |w1 - w1hat_n| - beta * Delta_n

discretised exactly for an error held over one Ts::

    Delta_n(k) = exp(-beta*Ts) * Delta_n(k-1) + gamma * (1 - exp(-beta*Ts))/beta * |e_n(k)|

(``gamma * Ts * |e_n(k)|`` for beta = 0). An error therefore fades with the time constant
1/beta: the forgetting turns the sum into a sliding window of about 1/beta seconds.

A member left behind (:class:`LostMembers`, an addition to the paper, on where T1 or Tc is
identified and off in its tests 1-4): Eq. (11) with the posterior error rewards a member for being
unsure (its update follows y more closely), so a member that converged to a wrong T2 and
explains the data worse can still lead the fusion. Where the data prefer another member by a
likelihood ratio of 100 and the member's T2 (or Tc, T1) is far from that member's, its weight
is held at zero while that lasts.

weights, Eq. (12-13)::

    a_n = 1 / (Delta_n + floor),   alpha_n = a_n / sum_i a_i

``floor`` (default 1e-12) keeps the division defined while every error is still zero;
all Delta start at 0, so the weights start equal.

fused output, Eq. (14): ``x_M = sum_n alpha_n x_n`` for ``w1, w2, ms, mL``; the fused
load time constant is ``T2_M = sum_n alpha_n T2_n`` with ``T2_n = 1/x_n[4]`` (the sum
of the members' T2, not of their 1/T2), which makes the estimate at t = 0 the mean of
the initial T2 values (3.5, 4, 3 and 3.5 x T2N for the paper's tests 1-4).

Which estimate of w1 the error uses is not stated by the paper: ``error_source="prior"``
uses the member's prediction before the update (its innovation), ``"posterior"``
(default) the updated estimate. The updated estimate is the innovation scaled by
R/(P_w1 + R), so the two differ through the members' covariances: a member that is
still uncertain is penalised less. The defaults and what they rest on are in
:data:`CONSTANTS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import MultipleModelEstimator, Reset, RunState
from .changes import ChangeDetection
from .config import FilterConfig, positive
from .errors import EstimatorConfigError
from .provenance import Constant, Constants
from .two_mass_model import INV_T2


CONSTANTS = Constants(
    Constant("gamma", 1e5, "1", "derived", "from the paper's Table 1 (test 1; Table 3 keeps it); it cancels out of "
             "Eq. (12) but for the floor"),
    Constant("beta", 10.0, "1/s", "derived", "from the paper's Table 1 (test 1; Table 3 keeps it): errors fade "
             "within about 0.1 s"),
    Constant("error_floor", 1e-12, "1", "derived", "from Eq. (12): keeps 1/Delta defined while every error is still "
             "zero, far below any accumulated error"),
    Constant("lost_window", 1.0, "s", "derived", "as the innovation test's window: long enough for a likelihood "
             "ratio of 100 between members 30 % apart in NIS, short enough to follow a change of the load"),
    Constant("lost_margin", 4.6, "1", "derived", "ln 100 to two digits: a likelihood ratio of 100, as the input "
             "search's lead (estimators.input_search)"),
    Constant("lost_spread", 0.10, "1", "derived", "the verdict's MEMBER_SPREAD (cosim.run.trust): a member this far "
             "from the one the data prefer would make the run's members disagree"),
    Constant("lost_converged", 0.05, "1", "derived", "as the load-step test's armed_below: while the best member's "
             "variance of 1/T2 is above this fraction of P0 the data have not yet chosen"),
    Constant("error_source", 1, "1 = posterior", "measured", "on tests/test_convergence.py's runs (true T2 0.5-6.5 "
             "T2N, 2-4 members, 3 seeds): the posterior error gives a mean T2 error about 2 % smaller; the prior "
             "wins above 4 T2N"),
)


def leaky_integral_coefficients(gamma: float, beta: float, Ts: float) -> tuple[float, float]:
    """``(decay, gain)`` of Eq. (11) discretised exactly for an error held over ``Ts``."""
    if beta > 0:
        decay = float(np.exp(-beta * Ts))
        return decay, gamma * (1.0 - decay) / beta
    return 1.0, gamma * Ts


def accumulate_errors(scores: np.ndarray, errors: np.ndarray, decay: float, gain: float) -> np.ndarray:
    """Eq. (11): ``Delta(k) = decay * Delta(k-1) + gain * |e(k)|``."""
    return decay * scores + gain * np.abs(errors)


def weights_from_errors(scores: np.ndarray, floor: float) -> np.ndarray:
    """Eq. (12-13): ``alpha_n = (1/(Delta_n + floor)) / sum_i 1/(Delta_i + floor)`` along the last axis."""
    inverse = 1.0 / (scores + floor)
    return inverse / inverse.sum(axis=-1, keepdims=True)


@dataclass(frozen=True)
class LostMembers:
    """Members the data have left behind, their weight held at zero (validated on construction).

    Each member's innovation log-likelihood is kept over about ``window`` seconds::

        l_n(k) = d l_n(k-1) - (nu_n^2 / S_n + ln S_n) / 2,   d = exp(-Ts / window)

    (the innovation ``nu_n`` of its update and its variance ``S_n``; the constant ln 2 pi is
    left out, it cancels between members). Member ``n`` is *lost* at sample ``k`` where

    - the data prefer the member ``b`` of the largest ``l`` by more than ``margin``:
      ``l_b - l_n > margin`` (a likelihood ratio of ``exp(margin)``);
    - ``b`` has converged: its variance of 1/T2 is below ``converged`` of P0 (while the
      best is still converging no member is judged; the lost one itself may well be unsure,
      which is what Eq. 11 rewarded it for);
    - one of its identified parameters is more than ``spread`` from ``b``'s: ``|T2_n / T2_b - 1|``
      (and ``Tc``, ``T1`` where identified).

    Its weight (Eq. 13) is then 0, the others' renormalised; it rejoins as soon as one condition
    fails, and Eq. (11)'s accumulated errors go on for every member.

    It applies where T1 or Tc is identified too (:func:`lost_members_of`): there a member can
    find a second explanation of the data (a soft shaft and a light load) and keep it. With T2
    alone every member has the drive's one model, and on gentle profiles the likeliest member
    early on is not yet the right one: holding the others made the identification table's
    first convergence worse there.
    """

    window: float = CONSTANTS.value("lost_window")
    margin: float = CONSTANTS.value("lost_margin")
    spread: float = CONSTANTS.value("lost_spread")
    converged: float = CONSTANTS.value("lost_converged")

    def __post_init__(self):
        for name in ("window", "margin", "spread"):
            object.__setattr__(self, name, positive(f"lost_members.{name}", getattr(self, name)))
        converged = positive("lost_members.converged", self.converged)
        if converged >= 1:
            raise EstimatorConfigError("lost_members.converged", "a fraction of P0 in (0, 1)", self.converged)
        object.__setattr__(self, "converged", converged)


def hold_lost(settings: LostMembers, model, weights: np.ndarray, likelihood: np.ndarray, x: np.ndarray,
              P_theta: np.ndarray, P0_theta: float) -> tuple[np.ndarray, np.ndarray]:
    """``(weights, lost)``: Eq. (13)'s ``weights`` ``(runs, n)`` with the lost members' at zero and
    the others renormalised, and the mask of those members, from each member's leaky
    log-likelihood ``likelihood`` ``(runs, n)``, posterior state ``x`` ``(runs, n, s)`` and
    variance of 1/T2 ``P_theta`` ``(runs, n)`` (:class:`LostMembers`)."""
    runs = np.arange(weights.shape[0])
    best = np.argmax(likelihood, axis=1)
    values = [1.0 / x[..., INV_T2]] + ([model.shaft_time_constant(x)] if model.joint else []) \
        + ([1.0 / x[..., -1]] if model.motor else [])
    far = np.zeros(weights.shape, dtype=bool)
    for value in values:
        far |= np.abs(value / value[runs, best][:, None] - 1.0) > settings.spread
    converged = P_theta[runs, best] < settings.converged * P0_theta
    lost = converged[:, None] & (likelihood[runs, best][:, None] - likelihood > settings.margin) & far
    if not lost.any():
        return weights, lost
    kept = np.where(lost, 0.0, weights)
    return kept / kept.sum(axis=1, keepdims=True), lost


def lost_members_of(layer: "SecondLayer", config) -> LostMembers | None:
    """The :class:`LostMembers` rule an MNEKF of ``layer`` applies with ``config``: the layer's,
    where T1 or Tc is identified, else None."""
    identifies_more = isinstance(config, FilterConfig) and (config.joint or config.motor)
    return layer.lost_members if identifies_more else None


@dataclass(frozen=True)
class SecondLayer:
    """The MNEKF's second layer (Eq. 11-12), validated on construction.

    Parameters
    ----------
    gamma
        the learning coefficient (> 0) of Eq. (11).
    beta
        the forgetting coefficient (>= 0, 1/s) of Eq. (11).
    error_source
        ``"prior"`` or ``"posterior"``, see the module docstring.
    error_floor
        the positive constant added to Delta_n before inverting it (Eq. 12).
    lost_members
        a :class:`LostMembers` (the default): where T1 or Tc is identified, a member the data
        have left behind gets weight 0; None: Eq. (12-13) as the paper has them, for its
        comparisons.
    """

    gamma: float = CONSTANTS.value("gamma")
    beta: float = CONSTANTS.value("beta")
    error_source: str = "posterior"  # CONSTANTS["error_source"]
    error_floor: float = CONSTANTS.value("error_floor")
    lost_members: LostMembers | None = LostMembers()

    def __post_init__(self):
        object.__setattr__(self, "gamma", positive("gamma", self.gamma))
        object.__setattr__(self, "beta", positive("beta", self.beta, allow_zero=True))
        if self.error_source not in ("prior", "posterior"):
            raise EstimatorConfigError("error_source", "'prior' or 'posterior'", self.error_source)
        object.__setattr__(self, "error_floor", positive("error_floor", self.error_floor))
        if self.lost_members is not None and not isinstance(self.lost_members, LostMembers):
            raise EstimatorConfigError("lost_members", "a LostMembers or None", self.lost_members)


class MNEKF(MultipleModelEstimator):
    """Multi-layer NEKF with ``len(initial_T2)`` members.

    Parameters
    ----------
    config
        the members' shared :class:`FilterConfig`.
    initial_T2
        initial load time constant of each member (s); the member's initial state is
        ``[0, 0, 0, 0, 1/T2_n]``.
    layer
        the second layer's coefficients (:class:`SecondLayer`).
    resets
        :class:`Reset` entries: members put back to their initial 1/T2 and P0 at a time.
    initial_Tc
        with ``config.identify == ("T2", "Tc")``: each member's initial shaft time constant
        (s); None, every member starts at ``config.Tc``.
    backend
        ``"auto"``, ``"native"`` or ``"numpy"``: the kernel in C steps the whole estimator
        (both layers) in one call per sample, the numpy code is the reference.
    changes
        a :class:`~estimators.changes.ChangeDetection`: detect a change of the load that
        nobody announces and correct the members at it (the detections in :attr:`changes`
        online, ``Trajectory.changes`` in a replay); None (the default here) for none, as in
        the paper, where ``resets`` announce every change.
    """

    kind = "MNEKF"

    def __init__(
        self,
        config: FilterConfig,
        initial_T2,
        *,
        layer: SecondLayer = SecondLayer(),
        resets: tuple[Reset, ...] = (),
        name: str = "MNEKF",
        backend: str = "auto",
        initial_Tc=None,
        changes: ChangeDetection | None = None,
    ):
        if not isinstance(layer, SecondLayer):
            raise EstimatorConfigError("layer", "a SecondLayer(gamma, beta, error_source, error_floor)", layer)
        self.layer = layer
        Ts = config.Ts if isinstance(config, FilterConfig) else 1.0
        self._decay, self._gain = leaky_integral_coefficients(layer.gamma, layer.beta, Ts)
        self._lost = lost = lost_members_of(layer, config)
        # math.exp, the C library's, as the estimator FMU computes it
        self._likelihood_decay = None if lost is None else math.exp(-Ts / lost.window)
        super().__init__(config, initial_T2, name=name, resets=resets, backend=backend, initial_Tc=initial_Tc,
                         changes=changes)

    @property
    def error_source(self) -> str:
        return self.layer.error_source

    @property
    def error_floor(self) -> float:
        return self.layer.error_floor

    def _native_engine(self):
        from .native.mnekf import NativeMNEKF

        return NativeMNEKF(self, {"decay": self._decay, "gain": self._gain, "floor": self.error_floor,
                                  "posterior": self.error_source == "posterior", "lost": self._lost,
                                  "likelihood_decay": self._likelihood_decay})

    def _initial_scores(self, runs: int) -> np.ndarray:
        return np.zeros((runs, self.n))

    def held_members(self) -> list[str]:
        if self._native is not None:
            held = self._native.arrays["held"]
        else:
            held = self._online.extra.get("held", np.zeros(self.n))
        return [label for label, h in zip(self.member_labels, np.reshape(held, -1)) if h]

    def _weigh(self, state: RunState, y: np.ndarray) -> np.ndarray:
        bank = state.bank
        if self.error_source == "prior":
            error = bank.innovation.reshape(state.runs, self.n)
        else:
            error = y[:, None] - bank.x[:, 0].reshape(state.runs, self.n)
        state.scores = accumulate_errors(state.scores, error, self._decay, self._gain)
        weights = weights_from_errors(state.scores, self.error_floor)
        lost = self._lost
        if lost is None:
            return weights
        runs, n = state.runs, self.n
        nu, S = bank.innovation.reshape(runs, n), bank.innovation_variance.reshape(runs, n)
        likelihood = state.extra.get("likelihood", np.zeros((runs, n)))
        likelihood = self._likelihood_decay * likelihood - 0.5 * (nu * nu / S + np.log(S))
        state.extra["likelihood"] = likelihood
        config = self.config
        weights, held = hold_lost(lost, config.model, weights, likelihood, bank.x.reshape(runs, n, -1),
                                  bank.P[:, INV_T2, INV_T2].reshape(runs, n), config.P0[INV_T2, INV_T2])
        state.extra["held"] = held.astype(float)
        return weights
