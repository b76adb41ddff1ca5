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

from dataclasses import dataclass

import numpy as np

from .base import MultipleModelEstimator, Reset, RunState
from .changes import ChangeDetection
from .config import FilterConfig, positive
from .errors import EstimatorConfigError
from .provenance import Constant, Constants


CONSTANTS = Constants(
    Constant("gamma", 1e5, "1", "derived", "from the paper's Table 1 (test 1; Table 3 keeps it); it cancels out of "
             "Eq. (12) but for the floor"),
    Constant("beta", 10.0, "1/s", "derived", "from the paper's Table 1 (test 1; Table 3 keeps it): errors fade "
             "within about 0.1 s"),
    Constant("error_floor", 1e-12, "1", "derived", "from Eq. (12): keeps 1/Delta defined while every error is still "
             "zero, far below any accumulated error"),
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
    """

    gamma: float = CONSTANTS.value("gamma")
    beta: float = CONSTANTS.value("beta")
    error_source: str = "posterior"  # CONSTANTS["error_source"]
    error_floor: float = CONSTANTS.value("error_floor")

    def __post_init__(self):
        object.__setattr__(self, "gamma", positive("gamma", self.gamma))
        object.__setattr__(self, "beta", positive("beta", self.beta, allow_zero=True))
        if self.error_source not in ("prior", "posterior"):
            raise EstimatorConfigError("error_source", "'prior' or 'posterior'", self.error_source)
        object.__setattr__(self, "error_floor", positive("error_floor", self.error_floor))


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
                                  "posterior": self.error_source == "posterior"})

    def _initial_scores(self, runs: int) -> np.ndarray:
        return np.zeros((runs, self.n))

    def _weigh(self, state: RunState, y: np.ndarray) -> np.ndarray:
        bank = state.bank
        if self.error_source == "prior":
            error = bank.innovation.reshape(state.runs, self.n)
        else:
            error = y[:, None] - bank.x[:, 0].reshape(state.runs, self.n)
        state.scores = accumulate_errors(state.scores, error, self._decay, self._gain)
        return weights_from_errors(state.scores, self.error_floor)
