"""The MNEKF on the kernel: one C call per online sample, one per whole replay."""

from __future__ import annotations

import numpy as np

from ..errors import FilterDivergedError
from ..load_steps import leave_out_step
from ..results import ESTIMATE_PARTS, Estimate, Trajectory, estimates_from_blocks
from ..two_mass_model import INV_T2
from .binding import REASONS, Record, buffer, ffi, filter_struct, layer_struct, lib, loads_for, loads_pointer


class Detector:
    """The kernel's change detection (``mnekf_detection``) and its state for ``runs`` runs
    (``mnekf_detector``), on buffers owned here."""

    def __init__(self, detection, config, n: int, runs: int):
        counts, s = detection.samples(config.Ts), config.states
        m = counts["hypotheses"]
        self.settings = ffi.new("mnekf_detection *")
        self.settings.threshold = detection.threshold
        self.settings.armed_level = detection.armed_below * config.P0[INV_T2, INV_T2]
        self.settings.spacing, self.settings.hypotheses = counts["spacing"], m
        self.settings.settle, self.settings.confirm, self.settings.repeats = (counts["settle"], counts["confirm"],
                                                                              detection.repeats)
        self.settings.reopen, self.settings.reopen_within = detection.reopen, detection.reopen_within
        self.settings.reopen_after, self.settings.reopen_hold = counts["reopen_after"], counts["reopen_hold"]
        self.arrays = {"D": np.zeros(runs * m * n * 2 * s), "a": np.zeros(runs * m * n * 2),
                       "J": np.zeros(runs * m * n * 3), "start": np.full(runs * m, -1.0),
                       "start_T2": np.zeros(runs * m), "stepped": np.zeros(runs * m), "T2_last": np.zeros(runs),
                       "last": np.full(runs, -1.0), "chain": np.zeros(runs), "detected": np.zeros(runs),
                       "stopped": np.zeros(runs), "T2_before": np.zeros(runs), "seen": np.full(runs, -1.0)}
        self.detected = self.arrays["detected"]
        self.struct = ffi.new("mnekf_detector *")
        for name, array in self.arrays.items():
            setattr(self.struct, name, buffer(name, array, array.shape))


class NativeSingleDetector:
    """:class:`~estimators.changes.SingleFilterDetector` in C: ``mnekf_detect`` and
    ``mnekf_detect_keep`` of one run of one member, on the NEKF's ``x`` and ``P`` in place."""

    def __init__(self, detection, config):
        self.filter = filter_struct(config)
        self.detector = Detector(detection, config, 1, 1)
        self.states = config.states
        self.record = Record(1, 1, self.states)
        self._posterior, self._T2 = self.record.arrays["members"][0, 0], self.record.arrays["T2"]
        self._y, self._u = np.zeros(1), np.zeros(1)
        self._p_y, self._p_u = buffer("y", self._y, (1,)), buffer("u", self._u, (1,))

    @property
    def T2_before(self) -> float:
        return float(self.detector.arrays["T2_before"][0])

    def before_update(self, sample: int, x: np.ndarray, P: np.ndarray, y: float) -> int:
        self._y[0] = y
        s = self.states
        lib.mnekf_detect(self.filter, self.detector.settings, self.detector.struct, 1, 1, sample,
                         buffer("x", x, (s,)), buffer("P", P, (s, s)), self._p_y)
        return int(self.detector.detected[0])

    def after_sample(self, u: float, x: np.ndarray, T2: float) -> None:
        self._u[0], self._posterior[:], self._T2[0] = u, x, T2
        lib.mnekf_detect_keep(self.filter, self.detector.settings, self.detector.struct, 1, 1, self._p_u,
                              self.record.struct)

    def clear(self) -> None:
        lib.mnekf_detect_clear(self.detector.settings, self.detector.struct, 1, self.states, 0)

    def load_step_found(self) -> None:
        lib.mnekf_detect_stepped(self.detector.settings, self.detector.struct, 0)


class NativeMNEKF:
    """The stepping of an :class:`~estimators.MNEKF` (its settings, its resets) in C."""

    def __init__(self, estimator):
        self.estimator = estimator
        self.n = estimator.n
        self.filter = filter_struct(estimator.config)
        self.layer = layer_struct(estimator._decay, estimator._gain, estimator.error_floor,
                                  estimator.error_source == "posterior")
        self.states = estimator.config.states
        samples = sorted(estimator.resets)
        self.reset_samples = np.array(samples, dtype=np.int32)
        self.reset_masks = np.zeros((len(samples), self.n), dtype=np.uint8)
        for i, sample in enumerate(samples):
            self.reset_masks[i, estimator.resets[sample]] = 1
        self.status = ffi.new("int *")
        self.failed = ffi.new("int *")
        self.restart()

    def _state(self, runs: int) -> dict:
        """Fresh state buffers for ``runs`` runs of the bank."""
        s = self.states
        return {
            "x": np.tile(self.estimator.initial_states, (runs, 1)),
            "P": np.broadcast_to(self.estimator.config.P0, (runs * self.n, s, s)).copy(),
            "scores": np.zeros(runs * self.n),
            "innovation": np.zeros(runs * self.n),
            "S": np.zeros(runs * self.n),
            "x0": np.tile(self.estimator.initial_states, (runs, 1)),
        }

    def _schedule(self):
        return (ffi.cast("int *", ffi.from_buffer(self.reset_samples)),
                ffi.cast("unsigned char *", ffi.from_buffer(self.reset_masks)))

    # -- online -----------------------------------------------------------------

    def restart(self) -> None:
        """The online estimator at sample 0 (its buffers are owned here, its struct points at them)."""
        self.arrays = self._state(1)
        self.record = Record(1, self.n, self.states)
        online = ffi.new("mnekf_online *")
        online.filter, online.layer, online.n = self.filter, self.layer, self.n
        for name, array in self.arrays.items():
            setattr(online, name, buffer(name, array, array.shape))
        online.record = self.record.struct[0]
        online.n_resets = len(self.reset_samples)
        online.reset_samples, online.reset_masks = self._schedule()
        detection = self.estimator.change_detection
        self.detector = None if detection is None else Detector(detection, self.estimator.config, self.n, 1)
        if self.detector is not None:
            online.detection, online.detector = self.detector.settings, self.detector.struct
        self.window = self._window()  # kept: the struct only points at it
        online.innovations = self.window
        self.loads = loads_for(self.estimator.config, self.n)
        online.loads = loads_pointer(self.loads)
        self.online = online
        self._block = self.record.block
        self.step = self._stepper()

    def _window(self):
        """The kernel's ``mnekf_window`` on the innovation monitor's buffers: the step writes
        each sample's innovations there itself, the monitor hears of them once a window."""
        self.monitor = self.estimator.innovation_monitor
        nu, S = self.monitor.window_buffers
        window = ffi.new("mnekf_window *")
        window.nu, window.S = buffer("nu", nu, nu.shape), buffer("S", S, S.shape)
        window.window, window.filled = self.monitor.window, self.monitor.rows_filled
        return window

    def sync_monitor(self) -> None:
        """Tell the innovation monitor of the samples written into its window so far."""
        self.monitor.written(self.online.sample)

    def _status(self, status: int) -> None:
        """What a step's non-zero status asks: close the innovation window, or a divergence."""
        if status == lib.MNEKF_WINDOW_FULL:
            self.monitor.written(self.online.sample)
        else:
            self._diverged(status)

    def _diverged(self, status: int):
        sample = self.online.sample
        raise FilterDivergedError(self.estimator.member_names[self.online.failed], sample,
                                  sample * self.estimator.config.Ts, REASONS[status])

    def _stepper(self):
        """``step(u, y)``: one sample (resets due included), the estimate after its
        measurement update. Everything it touches is bound once: per sample, the C call,
        and the estimate's copy, nothing looked up (the kernel writes the innovations into
        the monitor's window itself)."""
        online, advance, block, n = self.online, lib.mnekf_online_step, self._block, self.n
        estimate, handle = estimates_from_blocks(n, self.states), self._status
        report = self._reporter()
        if report is None:
            def step(u: float, y: float) -> Estimate:
                status = advance(online, u, y)
                if status:
                    handle(status)
                return estimate(block.copy())

            return step

        def step_detecting(u: float, y: float) -> Estimate:
            status = advance(online, u, y)
            if status:
                handle(status)
            report()
            return estimate(block.copy())

        return step_detecting

    def _reporter(self):
        """A function that hands the change the last sample detected (if any) to the estimator
        and tells the innovation test of a load step found, or None with neither to report."""
        online, estimator = self.online, self.estimator
        loads = None if self.loads is None else self.loads.struct  # its found_at: a struct field, cheaper than an array
        window = None if self.loads is None else estimator.config.load_steps.window
        if self.detector is None and loads is None:
            return None
        flag = None if self.detector is None else self.detector.detected
        T2_before = None if self.detector is None else self.detector.arrays["T2_before"]

        def report() -> None:
            if flag is not None and flag[0]:
                estimator._detected(online.sample - 1, int(flag[0]), float(T2_before[0]))  # STOPPED, REOPENED too
            if loads is not None and loads.found_at == online.sample - 1:
                leave_out_step(estimator.innovation_monitor, online.sample - 1, window)

        return report

    def last_estimate(self) -> Estimate | None:
        """The estimate of the last online sample (a copy), or None before the first."""
        return Estimate.from_block(self._block.copy(), self.n, self.states) if self.online.sample else None

    def reset(self, indices) -> None:
        mask = np.zeros(self.n, dtype=np.uint8)
        mask[indices] = 1
        self.sync_monitor()  # before the estimator restarts its test at this sample
        lib.mnekf_bank_reset(self.filter, self.n, self.online.x, self.online.P, self.online.x0,
                             ffi.cast("unsigned char *", ffi.from_buffer(mask)), self.online.loads)
        if self.detector is not None:
            lib.mnekf_detect_clear(self.detector.settings, self.detector.struct, self.n, self.states, 0)

    def row_writer(self, out: np.ndarray):
        """A function ``(u, y)`` that steps and writes the columns of the estimate into ``out``
        (one C call, ``mnekf_online_row``)."""
        p_out = buffer("out", out, (len(self.estimator.columns),))
        online, row, handle = self.online, lib.mnekf_online_row, self._status

        report = self._reporter()
        if report is None:
            def write(u: float, y: float) -> None:
                status = row(online, u, y, p_out)
                if status:
                    handle(status)

            return write

        def write_detecting(u: float, y: float) -> None:
            status = row(online, u, y, p_out)
            if status:
                handle(status)
            report()

        return write_detecting

    # -- replay -----------------------------------------------------------------

    def run(self, u: np.ndarray, y: np.ndarray) -> tuple[Trajectory, int, int, int]:
        """Replay ``(N, R)`` arrays; returns the trajectory, the samples done, the status
        and the flat index of a failed filter."""
        N, runs = y.shape
        n, s = self.n, self.states
        out = Trajectory(x=np.empty((N, runs, s)), T2=np.empty((N, runs)), members=np.empty((N, runs, n, s)),
                         P_diag=np.empty((N, runs, n, s)), weights=np.empty((N, runs, n)),
                         scores=np.empty((N, runs, n)), innovations=np.empty((N, runs, n)))
        record = Record(runs, n, s, arrays={f: getattr(out, f) for f in
                                            ("x", "T2", "members", "P_diag", "weights", "scores", "innovations")})
        arrays = self._state(runs)
        p = {name: buffer(name, a, a.shape) for name, a in arrays.items()}
        u = np.ascontiguousarray(u, dtype=float)
        y = np.ascontiguousarray(y, dtype=float)
        samples, masks = self._schedule()
        loads = loads_for(self.estimator.config, runs * n)
        detection = self.estimator.change_detection
        detector, changes, p_changes = ffi.NULL, None, ffi.NULL
        if detection is not None:
            detector = Detector(detection, self.estimator.config, n, runs)
            changes = np.zeros((N, runs))
            p_changes = buffer("changes", changes, (N, runs))
        done = lib.mnekf_run(self.filter, self.layer, runs, n, N, p["x"], p["P"], p["scores"], p["innovation"],
                             p["S"], p["x0"], len(self.reset_samples), samples, masks,
                             buffer("u", u, (N, runs), writable=False), buffer("y", y, (N, runs), writable=False),
                             record.struct, ffi.NULL if detector is ffi.NULL else detector.settings,
                             ffi.NULL if detector is ffi.NULL else detector.struct, p_changes,
                             loads_pointer(loads), self.status, self.failed)
        if changes is not None:
            out = Trajectory(*(getattr(out, f) for f in ESTIMATE_PARTS), changes=changes.astype(int))
        return out, done, self.status[0], self.failed[0]
