"""The classical nonlinear extended Kalman filter, NEKF (paper Section 3, Eq. 4-10).

A single filter written with plain matrices, as the equations read; the batched
:class:`~estimators.bank.FilterBank` does the same arithmetic for many filters at once
and is tested against this class.

State ``x = [w1, w2, ms, mL, 1/T2]``, input ``u = me``, measurement ``y = w1`` (Eq. 4);
``C = [1, 0, 0, 0, 0]``. Per sample ``k``:

1. update with ``y(k)``: ``S = C P C^T + R``, ``K = P C^T S^-1``,
   ``x(k|k) = x(k|k-1) + K (y - C x(k|k-1))``,
   ``P(k|k) = (I - K C) P (I - K C)^T + K R K^T`` (Joseph form);
2. prediction with ``u(k)``: ``x(k+1|k) = f_d(x(k|k), u(k))`` and, with the Jacobian
   ``F_E(k)`` of Eq. (8)-(9) at ``x(k|k)``, ``P(k+1|k) = F_E P(k|k) F_E^T + Q`` (Eq. 10).

``1/T2`` is clipped into ``config.inv_T2_bounds`` after each of the two. With the shaft
identified (``config.identify == ("T2", "Tc")``) the state has a sixth entry, psi (see
:mod:`estimators.two_mass_model`), clipped into ``config.psi_bounds``, and ``C`` a sixth 0.

With ``backend="native"`` (or ``"auto"`` when the kernel is built) the update, the
prediction and the check run in C on the same ``x`` and ``P``; the matrices below are the
reference they are tested against.

With ``changes`` (:mod:`estimators.changes`) the filter is the detector's only member: the
test on the prior before each update, the correction of ``x`` and ``P`` at a detection, the
signatures through the prediction after it (in C with the native backend).
"""

from __future__ import annotations

import numpy as np

from .changes import ChangeDetection, ChangeRecord, SingleFilterDetector
from .config import FilterConfig, initial_states, state_vector
from .consistency import monitor_for
from .errors import EstimatorConfigError, FilterDivergedError
from .native import resolve_backend
from .reporting import Reporting, shaft_std
from .results import ESTIMATE_PARTS, Estimate, Trajectory
from .load_steps import LoadStepTest, leave_out_step
from .two_mass_model import INV_T2, ML, PSI


class NEKF(ChangeRecord, Reporting):
    """One NEKF started at ``initial_T2`` (s), or at a full ``initial_state``; with the shaft
    identified, at ``initial_Tc`` (s; None: ``config.Tc``); ``changes`` a
    :class:`~estimators.changes.ChangeDetection`, or None (the default) for no detection."""

    kind = "NEKF"

    def __init__(self, config: FilterConfig, initial_T2: float | None = None, *, initial_state=None, name: str = "NEKF",
                 backend: str = "auto", initial_Tc: float | None = None, changes: ChangeDetection | None = None):
        if not isinstance(config, FilterConfig):
            raise EstimatorConfigError("config", "a FilterConfig", config)
        self._use_detection(changes)
        if (initial_T2 is None) == (initial_state is None):
            raise EstimatorConfigError("initial_T2", "either initial_T2 or initial_state", (initial_T2, initial_state))
        self.config = config
        self.model = config.model
        self.name = name
        if initial_state is not None:
            self.initial_state = state_vector("initial_state", initial_state, config.states)
        else:
            self.initial_state = initial_states(config, [initial_T2], None if initial_Tc is None else [initial_Tc])[0]
        self.C = np.zeros((1, config.states))
        self.C[0, 0] = 1.0
        self.backend = resolve_backend(backend)
        if self.backend == "native":
            from .native.bank import NativeSingle

            self._native = NativeSingle(config)
        else:
            self._native = None
        self._restart()

    def _restart(self) -> None:
        self.x = self.initial_state.copy()
        self.P = np.array(self.config.P0)
        self.sample = 0
        self.innovation_variance = 1.0  # S of the last update
        self.innovation_monitor = monitor_for(1, self.config.Ts)
        self._posterior_var = self.P[INV_T2, INV_T2]
        self._posterior_x = self.x[INV_T2]
        self._posterior_parameters = (self.x[INV_T2:].copy(), self.P[INV_T2:, INV_T2:].copy())
        self._forget_changes()
        self._detector = None if self.change_detection is None else self._new_detector()
        settings = self.config.load_steps
        if self._native is not None:
            self._load_steps = self._native.load_steps()
        else:
            self._load_steps = (None if settings is None else
                                LoadStepTest(settings, 1, self.config.states, self.config.P0, self.config.joint))
        self.last_decision = 0  # the detector's at the last sample (see ChangeDetector.before_update)

    def _new_detector(self):
        if self._native is not None:
            from .native.mnekf import NativeSingleDetector

            return NativeSingleDetector(self.change_detection, self.config)
        return SingleFilterDetector(self.change_detection, self.config)

    @property
    def samples_done(self) -> int:
        return self.sample

    @property
    def member_names(self) -> list[str]:
        return [self.name]

    @property
    def member_labels(self) -> list[str]:
        return []  # a single filter is its own only member: no member columns

    def member_T2_std(self) -> np.ndarray:
        return np.array([np.sqrt(self._posterior_var) / self._posterior_x ** 2])

    def member_Tc_std(self) -> np.ndarray | None:
        if not self.config.joint:
            return None
        parameters, block = self._posterior_parameters
        return shaft_std(self.config.T1, parameters[None], block[None])

    def information_left(self) -> np.ndarray:
        return np.array([self._posterior_var / self.config.P0[INV_T2, INV_T2]])

    def innovation_test(self):
        return self.innovation_monitor.result()

    def _clip(self) -> None:
        lo, hi = self.config.inv_T2_bounds
        self.x[INV_T2] = min(max(self.x[INV_T2], lo), hi)
        if self.config.joint:
            lo, hi = self.config.psi_bounds
            self.x[PSI] = min(max(self.x[PSI], lo), hi)

    def update(self, y: float) -> float:
        if self._native is not None:
            innovation = self._native.update(self.x, self.P, y, self._load_steps)
            self.innovation_variance = self._native.innovation_variance
            return innovation
        C, P, R = self.C, self.P, self.config.R
        S = (C @ P @ C.T)[0, 0] + R
        self.innovation_variance = float(S)
        K = P @ C.T / S
        innovation = float(y - (C @ self.x)[0])
        self.x = self.x + K[:, 0] * innovation
        I_KC = np.eye(self.config.states) - K @ C
        P = I_KC @ P @ I_KC.T + R * (K @ K.T)
        self.P = 0.5 * (P + P.T)
        self._clip()
        if self._load_steps is not None:
            self._load_steps.update(self.sample, np.array([innovation]), np.array([float(S)]), K.T, self.P[None])
        return innovation

    def predict(self, u: float) -> None:
        if self._native is not None:
            self._native.predict(self.x, self.P, u, self._load_steps)
            return
        steps = self._load_steps
        Q = self.config.Q
        if steps is not None:
            steps.arm(self.P[None])
            Q = Q.copy()
            Q[ML, ML] = steps.walk(Q[ML, ML])[0]
        self.x, F = self.model.transition(self.x, u)
        P = F @ self.P @ F.T + Q
        self.P = 0.5 * (P + P.T)
        self._clip()
        if steps is not None:
            steps.predict(self.sample, F[None])

    def step(self, u: float, y: float) -> Estimate:
        """Update with ``y = w1(k)``, then predict with ``u = me(k)``; returns x(k|k)."""
        detector = self._detector
        decision = 0 if detector is None else detector.before_update(self.sample, self.x, self.P, y)
        innovation = self.update(y)
        if self._load_steps is not None and self._load_steps.found[0]:
            if detector is not None:
                detector.load_step_found()  # as the MNEKF's (MultipleModelEstimator._advance)
            leave_out_step(self.innovation_monitor, self.sample, self.config.load_steps.window)
        self.innovation_monitor.add(innovation, self.innovation_variance)
        self._posterior_var, self._posterior_x = self.P[INV_T2, INV_T2], self.x[INV_T2]
        if self.config.joint:
            self._posterior_parameters = (self.x[INV_T2:].copy(), self.P[INV_T2:, INV_T2:].copy())
        estimate = Estimate(
            x=self.x.copy(),
            T2=1.0 / self.x[INV_T2],
            members=self.x[None, :].copy(),
            P_diag=np.diag(self.P)[None, :].copy(),
            weights=np.ones(1),
            scores=np.zeros(1),
            innovations=np.array([innovation]),
        )
        self.predict(u)
        self._check()
        if detector is not None:
            detector.after_sample(u, estimate.x, estimate.T2)
            if decision:
                self._detected(self.sample, decision, detector.T2_before)
            self.last_decision = decision
        self.sample += 1
        return estimate

    def _check(self) -> None:
        time = self.sample * self.config.Ts
        if self._native is not None:
            reason = self._native.check(self.x, self.P)
            if reason:
                raise FilterDivergedError(self.name, self.sample, time, reason)
            return
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.P))):
            raise FilterDivergedError(self.name, self.sample, time, "state or covariance is not finite")
        try:
            np.linalg.cholesky(self.P)
        except np.linalg.LinAlgError:
            raise FilterDivergedError(self.name, self.sample, time, "covariance P is no longer positive definite") from None

    def run(self, u, y) -> Trajectory:
        """Replay ``u``, ``y`` of shape ``(N,)`` (or ``(N, R)``, one run after the other)
        from the initial state; the online state is left as it was."""
        u = np.asarray(u, dtype=float)
        y = np.asarray(y, dtype=float)
        if u.shape != y.shape or u.ndim not in (1, 2) or u.shape[0] < 1:
            raise EstimatorConfigError("u, y", "two arrays of the same shape (N,) or (N, R)", (u.shape, y.shape))
        if u.ndim == 2:
            runs = [self.run(u[:, r], y[:, r]) for r in range(u.shape[1])]
            changes = None if self._detector is None else np.stack([t.changes for t in runs], axis=1)
            return Trajectory(*(np.stack([getattr(t, f) for t in runs], axis=1) for f in ESTIMATE_PARTS),
                              changes=changes)
        saved = self.__dict__.copy()
        self._restart()
        estimates, decisions = [], []
        try:
            for k in range(len(u)):
                estimates.append(self.step(u[k], y[k]))
                decisions.append(self.last_decision)
        except FilterDivergedError as error:
            error.partial = _stack(estimates, decisions if self._detector is not None else None)
            raise
        finally:
            self.__dict__.update(saved)  # the online state (x, P, monitor, detector ...) as it was
        return _stack(estimates, decisions if self._detector is not None else None)


def _stack(estimates: list[Estimate], decisions: list[int] | None = None) -> Trajectory | None:
    if not estimates:
        return None
    changes = None if decisions is None else np.array(decisions, dtype=int)
    return Trajectory(*(np.stack([np.asarray(getattr(e, f)) for e in estimates]) for f in ESTIMATE_PARTS),
                      changes=changes)
