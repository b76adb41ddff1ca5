"""The shared machinery of every estimator (NEKF, MNEKF, MMAE, IMM): one sample's sequence.

Each of them is a :class:`~estimators.bank.FilterBank` (the first layer; a single NEKF is a
bank of one) plus a rule that turns the members' errors into weights (the second layer).
Online use calls :meth:`step` once per sample; :meth:`run` replays whole arrays, optionally
batched over ``R`` runs at once (``R * n`` filters advanced together), without touching the
online state. Per sample ``k`` (:meth:`MultipleModelEstimator._advance`, the numpy reference of
the kernel's ``mnekf_sample``):

1. the resets due (members back to their initial 1/T2 and P0);
2. the change test on the members' prior (:mod:`estimators.changes`), which may correct them;
3. the measurement update with ``y = w1(k)`` (:meth:`~estimators.bank.FilterBank.update`), the
   change test's signatures through it, the load-step test (:mod:`estimators.load_steps`),
   which may correct a filter and hands the step to the change test as a nuisance;
4. the second layer's weights and the fused estimate (Eq. 11-14), recorded;
5. the prediction with ``u = me(k)`` (or what a measurement delay, a current loop and an
   averaged speed make of it, :mod:`estimators.inputs`) and the load-step test's walk of the
   load, both tests' signatures through it, the check of every filter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .bank import FilterBank
from .changes import ChangeDetection, ChangeDetector, ChangeRecord
from .consistency import monitor_for
from .config import FilterConfig, initial_states
from .errors import EstimatorConfigError, FilterDivergedError
from .inputs import applied_torque, torque_state
from .load_steps import LoadStepTest, leave_out_step
from .native import resolve_backend
from .reporting import Reporting, shaft_std
from .results import ESTIMATE_PARTS, Estimate, Trajectory
from .two_mass_model import INV_T2, ML, PSI


def sample_at(time: float, Ts: float) -> int:
    """The first sample ``k`` with ``k * Ts >= time``: where a reset, or a plant event, at
    ``time`` takes effect. A time within 1e-9 of a sample is that sample (``3.0 / 0.005``
    is 600 however it rounds); off the grid it is the next one, never the one before, so a
    reset never comes a sample before the change it answers."""
    return int(math.ceil(time / Ts - 1e-9))


@dataclass(frozen=True)
class Reset:
    """Reset the listed members (1-based, ``NEKF1`` is 1) at ``time`` (s): at the first
    sample at or after it (:func:`sample_at`), or with a measurement delay of ``d`` samples
    (``FilterConfig.delay``) ``d`` samples after that, when the change reaches the filters."""

    time: float
    filters: tuple[int, ...]


@dataclass
class RunState:
    """What the hooks of an estimator work on during one (batched) run: the bank of
    ``runs * n`` filters, each run's second-layer scores, whatever a subclass keeps between
    samples (``extra``, e.g. the IMM's mixing), and the tests."""

    bank: FilterBank
    runs: int
    scores: np.ndarray  # (runs, n)
    extra: dict = field(default_factory=dict)
    detector: ChangeDetector | None = None
    loads: LoadStepTest | None = None
    inputs: dict | None = None  # what the torque the filters take is made with (estimators.inputs), or None


class MultipleModelEstimator(ChangeRecord, Reporting):
    """Base class: a bank of ``n`` NEKFs differing in their initial ``1/T2`` (and, with the
    shaft identified, their initial ``Tc``: ``initial_Tc``, one per member); a single NEKF is
    the bank of one with weight 1.

    Subclasses define :meth:`_initial_scores` and :meth:`_weigh` (and may override
    :meth:`_before_predict`), and may step wholly in the native kernel
    (:meth:`_native_engine`).

    ``backend``: ``"auto"`` (the native kernel when it is built, else numpy with one
    warning), ``"native"`` or ``"numpy"`` (the reference); see :mod:`estimators.native`.
    The backend in use is :attr:`backend`.

    ``changes``: a :class:`~estimators.changes.ChangeDetection` to detect a change of the
    load nobody announces and correct the members at it (the detections in :attr:`changes`
    online, ``Trajectory.changes`` in a replay); None (the default) for none, as in the
    paper, where ``resets`` announce every change.
    """

    kind = "multiple-model"

    def __init__(self, config: FilterConfig, initial_T2, *, name: str, resets=(), backend: str = "auto",
                 initial_Tc=None, changes: ChangeDetection | None = None):
        if not isinstance(config, FilterConfig):
            raise EstimatorConfigError("config", "a FilterConfig", config)
        self._use_detection(changes)
        if not isinstance(name, str) or not name:
            raise EstimatorConfigError("name", "a non-empty string", name)
        self.config = config
        self.name = name
        self.initial_states = initial_states(config, initial_T2, initial_Tc)
        self.n = self.initial_states.shape[0]
        self.resets = self._validate_resets(resets)
        self.backend = resolve_backend(backend)
        self.innovation_monitor = monitor_for(self.n, config.Ts, restarts=self.resets, reach=self._span_reach())
        self._forget_changes()
        self._native = self._native_engine() if self.backend == "native" else None
        self._online = self._start(1) if self._native is None else None
        self._sample = 0
        self._last: Estimate | None = None  # the numpy path's last online estimate
        if self._native is not None:
            # the kernel's step bound on the instance: a sample costs one Python call, not two
            self.step = self._native.step

    @property
    def member_names(self) -> list[str]:
        return [f"{self.name}.NEKF{i + 1}" for i in range(self.n)]

    def filter_names(self, runs: int) -> list[str]:
        """The filters' names in divergence errors, for a replay of ``runs`` runs."""
        if runs == 1:
            return self.member_names
        return [f"{self.name}[run {r}].NEKF{i + 1}" for r in range(runs) for i in range(self.n)]

    @property
    def member_labels(self) -> list[str]:
        return self.member_names

    @property
    def states(self) -> np.ndarray:
        """The online members' states ``(n, s)`` (x(k+1|k) after the last step), a copy."""
        if self._native is not None:
            return self._native.arrays["x"].copy()
        return self._online.bank.x.copy()

    @property
    def covariances(self) -> np.ndarray:
        """The online members' covariances ``(n, s, s)`` (P(k+1|k)), a copy."""
        if self._native is not None:
            return self._native.arrays["P"].copy()
        return self._online.bank.P.copy()

    @property
    def band_covariances(self) -> np.ndarray:
        """The covariances the online members' bands come from ``(n, s, s)`` (at k+1|k): P less the
        opening's part (:mod:`estimators.opening`), a copy."""
        if self._native is not None:
            arrays = self._native.arrays
            return arrays["P"] - arrays["E"] if self.config.opening is not None else arrays["P"].copy()
        return self._online.bank.band().copy()

    def _posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """The members' ``x(k|k)`` and ``diag P(k|k)`` at the last online sample, ``(n, s)``
        each (before the first sample: the initial states and P0)."""
        last = self._native.last_estimate() if self._native is not None else self._last
        if last is None:
            return self.initial_states, np.tile(np.diag(self.config.P0), (self.n, 1))
        return last.members, last.P_diag

    def member_T2_std(self) -> np.ndarray:
        x, P_diag = self._posterior()
        return np.sqrt(P_diag[:, INV_T2]) / x[:, INV_T2] ** 2

    def member_Tc_std(self) -> np.ndarray | None:
        if not self.config.joint:
            return None
        x = self._posterior()[0]
        started = self.samples_done > 0
        parameters = slice(INV_T2, None)
        k = self.config.states - INV_T2
        if started:  # the band's P(k+1|k) less the walk of Q the prediction added (estimators.opening)
            block = self.band_covariances[:, parameters, parameters] - self.config.Q[parameters, parameters]
        else:
            block = np.broadcast_to(self.config.P0[parameters, parameters], (self.n, k, k))
        return shaft_std(self.config.T1, x[:, parameters], block)

    def member_T1_std(self) -> np.ndarray | None:
        if not self.config.motor:
            return None
        x, P_diag = self._posterior()
        return np.sqrt(P_diag[:, -1]) / x[:, -1] ** 2

    def information_left(self) -> np.ndarray:
        return self._posterior()[1][:, INV_T2] / self.config.P0[INV_T2, INV_T2]

    @property
    def change_statistic(self) -> float:
        """The change test's statistic at the last online sample: over the hypotheses old enough to
        detect, the largest of the members' smallest ``lambda`` (:mod:`estimators.changes`); 0
        without the test or while it is not armed."""
        if self.change_detection is None or self.samples_done == 0:
            return 0.0
        if self._native is not None:
            return float(self._native.state["detector"]["level"][0])
        return float(self._online.detector.level[0])

    def load_step_state(self) -> dict[str, np.ndarray] | None:
        """The online load-step test's state after the last sample (copies of the arrays of
        ``mnekf_loads``, :mod:`estimators.layout`: ``found``, ``armed``, ``fitted`` ... one row per
        member), or None without the test (:mod:`estimators.load_steps`)."""
        if self.config.load_steps is None:
            return None
        arrays = self._native.state["loads"] if self._native is not None else self._online.loads.arrays
        return {name: array.copy() for name, array in arrays.items()}

    def sample_log_likelihood(self) -> float:
        """The log-likelihood of the last online sample's innovations under the filters' own
        model, weighted by the second layer: ``sum_j w_j (-1/2) (log(2 pi S_j) + nu_j^2 / S_j)``
        (0 before the first sample). What :mod:`estimators.input_search` compares candidates by."""
        if self.samples_done == 0:
            return 0.0
        if self._native is not None:
            bank = self._native.arrays
            nu, S, weights = bank["innovation"], bank["S"], self._native.record.arrays["weights"][0]
        else:
            bank = self._online.bank
            nu, S, weights = bank.innovation, bank.innovation_variance, self._last.weights
        return float(-0.5 * np.dot(weights, np.log(2 * np.pi * S) + nu * nu / S))

    def innovation_test(self):
        if self._native is not None:
            self._native.sync_monitor()
        return self.innovation_monitor.result()

    def innovation_untested(self) -> str | None:
        if self._native is not None:
            self._native.sync_monitor()
        return self.innovation_monitor.untested()

    def _span_reach(self) -> int:
        """How many samples after its first sample a span left out of the innovation test can be
        named: a load step at most the load-step test's window after its oldest onset; a change
        at most the change test's window after its onset, and a chain of up to ``repeats`` + 1
        changes, each within ``confirm`` of the next, is tested again at the last (with two
        samples' margin for the sample a finding is reported on)."""
        reach = 0
        if self.config.load_steps is not None:
            reach = self.config.load_steps.window
        if self.change_detection is not None:
            durations = self.change_detection.samples(self.config.Ts)
            chain = (self.change_detection.repeats + 1) * durations["confirm"]
            reach = max(reach, durations["hypotheses"] * durations["spacing"] + chain)
        return reach + 2

    def _validate_resets(self, resets) -> dict[int, np.ndarray]:
        schedule: dict[int, list[int]] = {}
        for reset in resets:
            if not isinstance(reset, Reset):
                raise EstimatorConfigError("resets", "a list of Reset(time, filters)", reset)
            if not np.isfinite(reset.time) or reset.time < 0:
                raise EstimatorConfigError("resets.time", "a time >= 0 (s)", reset.time)
            filters = list(reset.filters)
            if not filters or any(not isinstance(f, (int, np.integer)) or not 1 <= f <= self.n for f in filters):
                raise EstimatorConfigError("resets.filters", f"filter numbers between 1 and {self.n}", reset.filters)
            # with a measurement delay the filters are d samples behind: the change a reset answers
            # reaches them d samples after its time
            sample = sample_at(reset.time, self.config.Ts) + self.config.delay
            schedule.setdefault(sample, []).extend(f - 1 for f in filters)
        return {k: np.array(sorted(set(v))) for k, v in schedule.items()}

    # -- hooks -----------------------------------------------------------------

    def _initial_scores(self, runs: int) -> np.ndarray:
        raise NotImplementedError

    def _weigh(self, state: RunState, y: np.ndarray) -> np.ndarray:
        """Update ``state.scores`` after the measurement update; return weights ``(runs, n)``."""
        raise NotImplementedError

    def _before_predict(self, state: RunState, weights: np.ndarray) -> None:
        """Called between the measurement update and the prediction (IMM mixing)."""

    def _native_engine(self):
        """An engine that steps this estimator wholly in C, or None: then only the bank
        runs natively and the second layer stays numpy."""
        return None

    def kernel_image(self):
        """This estimator as the native kernel holds it at sample 0
        (:class:`estimators.native.mnekf.KernelImage`), or None where the kernel cannot step it
        whole (a second layer that exists in numpy only, or no kernel built)."""
        from . import native

        if not native.available():
            return None
        engine = self._native if self._native is not None else self._native_engine()
        return None if engine is None else engine.image()

    # -- stepping --------------------------------------------------------------

    @property
    def samples_done(self) -> int:
        return self._native.sample if self._native is not None else self._sample

    def _start(self, runs: int) -> RunState:
        if self.backend == "native":
            from .native.bank import NativeFilterBank as Bank
        else:
            Bank = FilterBank
        config = self.config
        bank = Bank(config, np.tile(self.initial_states, (runs, 1)), self.filter_names(runs))
        detecting = self.change_detection is not None
        detector = ChangeDetector(self.change_detection, config, self.n, runs) if detecting else None
        loads = (None if config.load_steps is None else
                 LoadStepTest(config.load_steps, runs * self.n, config, detecting))
        return RunState(bank=bank, runs=runs, scores=self._initial_scores(runs), detector=detector, loads=loads,
                        inputs=torque_state(config, runs))

    def _advance(self, state: RunState, sample: int, u: np.ndarray, y: np.ndarray):
        """One sample of every run (the module docstring): returns the record of the sample's
        estimates and the change test's decisions (None without it)."""
        bank, runs, n, config = state.bank, state.runs, self.n, self.config
        detector, loads = state.detector, state.loads
        measured = y[0] if runs == 1 else np.repeat(y, n)
        due = self.resets.get(sample)
        if due is not None:
            reset = (np.arange(runs)[:, None] * n + due[None, :]).reshape(-1)
            bank.reset(reset)
            if loads is not None:
                loads.reset(reset)
            if detector is not None:
                for r in range(runs):
                    detector.restart(r)
        detected = None
        if detector is not None:
            eps, S = bank.prior_innovation(measured)
            detected = detector.before_update(sample, eps, S, bank.x, bank.P)
            if loads is not None:  # a corrected state: what the load hypotheses summed no longer holds
                for r in np.flatnonzero(detected > 0):
                    loads.clear(slice(r * n, (r + 1) * n))
        bank.update(measured)
        if detector is not None:
            detector.through_update(bank.K)
        if loads is not None:
            found = None if detector is None else (lambda f: detector.load_step_found(f, loads, sample))
            loads.after_update(sample, bank.innovation, bank.innovation_variance, bank.K, bank.x, bank.P,
                               config.clip, found)
        weights = self._weigh(state, y)
        states = config.states
        members = bank.x.reshape(runs, n, states).copy()  # the prediction may work in place (native bank)
        fused = (weights[:, None, :] @ members)[:, 0, :]
        T2 = (weights / members[..., INV_T2]).sum(axis=1)  # Eq. (14) applied to T2
        fused[:, INV_T2] = 1.0 / T2  # so that the fused state is [w1, w2, ms, mL, 1/T2_M]
        model = config.model
        if config.motor:  # 1/T1 of the fused T1, Eq. (14) applied to T1
            fused[:, -1] = 1.0 / (weights / members[..., -1]).sum(axis=1)
        if config.joint:  # and psi of the fused Tc, Eq. (14) applied to Tc
            Tc = (weights * model.shaft_time_constant(members)).sum(axis=1)
            fused[:, PSI] = (model.inverse_T1(fused) + fused[:, INV_T2]) / Tc
        record = (
            fused,
            T2,
            members,
            np.diagonal(bank.band(), axis1=1, axis2=2).reshape(runs, n, states).copy(),
            weights,
            state.scores,
            bank.innovation.reshape(runs, n),
        )
        self._before_predict(state, weights)
        walk = None if loads is None else loads.walk(bank.P, config.Q[ML, ML])
        torque = applied_torque(config, state.inputs, sample, u)
        bank.predict(torque[0] if runs == 1 else np.repeat(torque, n), walk)
        if loads is not None:
            loads.through_prediction(sample, bank.F, bank.x)
        if detector is not None:
            detector.through_prediction(bank.F, T2)
        bank.check(sample)
        return record, detected

    def step(self, u: float, y: float) -> Estimate:
        """Process one sample: measurement ``y = w1(k)``, then input ``u = me(k)`` held to k+1.

        Returns the estimate after the measurement update of sample ``k``.
        """
        if self._native is not None:
            return self._native.step(u, y)
        state = self._online
        record, detected = self._advance(state, self._sample, np.array([u], float), np.array([y], float))
        if detected is not None and detected[0]:
            self._detected(self._sample, int(detected[0]), float(state.detector.T2_before[0]))
        if state.loads is not None and state.loads.found.any():
            leave_out_step(self.innovation_monitor, self._sample, self.config.load_steps.window)
        self.innovation_monitor.add(state.bank.innovation, state.bank.innovation_variance)
        self._sample += 1
        self._last = Estimate(*(part[0] for part in record))
        return self._last

    def reset(self, filters) -> None:
        """Reset members (1-based numbers) of the online estimator to their initial 1/T2 (and
        psi) and P0."""
        filters = list(filters)
        if any(not isinstance(f, (int, np.integer)) or not 1 <= f <= self.n for f in filters):
            raise EstimatorConfigError("filters", f"filter numbers between 1 and {self.n}", filters)
        if self._native is not None:
            self._native.reset(np.array(filters, dtype=int) - 1)
        else:
            indices = np.array(filters, dtype=int) - 1
            self._online.bank.reset(indices)
            if self._online.loads is not None:
                self._online.loads.reset(indices)
            if self._online.detector is not None:
                self._online.detector.restart(0)
        self.innovation_monitor.restart()

    def row_writer(self, out: np.ndarray):
        if self._native is not None:
            return self._native.row_writer(out)
        return super().row_writer(out)

    def run(self, u, y) -> Trajectory:
        """Replay arrays ``u``, ``y`` of shape ``(N,)``, or ``(N, R)`` for ``R`` runs at once.

        On divergence the :class:`FilterDivergedError` carries the estimates up to the
        failing sample in its ``partial`` attribute.
        """
        u, y, single = _replay_arrays(u, y)
        N, runs = y.shape
        if self._native is not None:
            return self._native_run(u, y, single)
        state = self._start(runs)
        n, states = self.n, self.config.states
        out = Trajectory(
            x=np.empty((N, runs, states)),
            T2=np.empty((N, runs)),
            members=np.empty((N, runs, n, states)),
            P_diag=np.empty((N, runs, n, states)),
            weights=np.empty((N, runs, n)),
            scores=np.empty((N, runs, n)),
            innovations=np.empty((N, runs, n)),
            changes=np.zeros((N, runs), dtype=int) if self.detects_changes else None,
        )
        arrays = (out.x, out.T2, out.members, out.P_diag, out.weights, out.scores, out.innovations)
        for k in range(N):
            try:
                record, detected = self._advance(state, k, u[k], y[k])
            except FilterDivergedError as error:
                error.partial = _trim(out, k, single)
                raise
            for target, value in zip(arrays, record):
                target[k] = value
            if detected is not None:
                out.changes[k] = detected
        return _trim(out, N, single)

    def _native_run(self, u, y, single: bool) -> Trajectory:
        N, runs = y.shape
        out, done, status, failed = self._native.run(u, y)
        if done < N:
            from .native.binding import REASONS

            name = self.filter_names(runs)[failed]
            error = FilterDivergedError(name, done, done * self.config.Ts, REASONS[status])
            error.partial = _trim(out, done, single)
            raise error
        return _trim(out, N, single)


def _replay_arrays(u, y):
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim not in (1, 2) or u.shape[0] < 1:
        raise EstimatorConfigError("u, y", "two arrays of the same shape (N,) or (N, R)", (u.shape, y.shape))
    single = u.ndim == 1
    if single:
        u, y = u[:, None], y[:, None]
    return u, y, single


def _trim(out: Trajectory, N: int, single: bool) -> Trajectory:
    def cut(a):
        if a is None:
            return None
        a = a[:N]
        return a[:, 0] if single else a

    return Trajectory(*(cut(getattr(out, f)) for f in ESTIMATE_PARTS + ("changes",)))
