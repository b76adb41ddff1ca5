"""An NEKF or MNEKF on the kernel: one C call per online sample (``mnekf_online_row`` /
``mnekf_online_step``), one per whole replay (``mnekf_run``); the state on arrays allocated
from the one layout declaration (:mod:`estimators.layout`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..changes import detector_dims
from ..errors import FilterDivergedError
from ..load_steps import leave_out_step, loads_dims
from ..results import ESTIMATE_PARTS, Estimate, Trajectory, estimates_from_blocks
from .binding import (REASONS, Record, buffer, detection_struct, ffi, filter_struct, layer_struct, lib,
                      load_steps_struct, state_struct)


@dataclass(frozen=True)
class KernelImage:
    """An estimator as the kernel holds it (:meth:`NativeMNEKF.image`): the settings structs
    (cffi; ``detection`` and ``load_steps`` None where off), the state by struct name as
    ``(dims, arrays by dotted path)``, and the members whose columns its row publishes."""

    filter: object
    layer: object
    detection: object | None
    load_steps: object | None
    state: dict
    published: int


class NativeMNEKF:
    """The stepping of an :class:`~estimators.MNEKF` or :class:`~estimators.NEKF` (its
    settings, its resets) in C; ``layer`` the second layer's coefficients in the kernel's terms
    (``decay``, ``gain``, ``floor``, ``posterior``)."""

    def __init__(self, estimator, layer: dict):
        self.estimator = estimator
        self.n = estimator.n
        config = estimator.config
        self.filter = filter_struct(config)
        self.layer = layer_struct(layer["decay"], layer["gain"], layer["floor"], layer["posterior"],
                                  layer.get("lost"), layer.get("likelihood_decay"))
        detection = estimator.change_detection
        self.detection = ffi.NULL if detection is None else detection_struct(detection, config)
        self.load_steps = ffi.NULL if config.load_steps is None else load_steps_struct(config.load_steps)
        self.states = config.states
        samples = sorted(estimator.resets)
        self.reset_samples = np.array(samples, dtype=np.int32)
        self.reset_masks = np.zeros((len(samples), self.n), dtype=np.uint8)
        for i, sample in enumerate(samples):
            self.reset_masks[i, estimator.resets[sample]] = 1
        self.status = ffi.new("int *")
        self.restart()

    def _estimator(self, target, runs: int) -> dict:
        """Fill the ``mnekf_estimator`` ``target`` for ``runs`` runs: settings, fresh state (its
        arrays returned, by struct and path; kept alive by the caller), the reset schedule."""
        estimator, config = self.estimator, self.estimator.config
        s, n = self.states, self.n
        dims = {"mnekf_bank": {"filters": runs * n, "states": s}}
        bank, bank_struct = state_struct("mnekf_bank", dims["mnekf_bank"])
        bank["x"][:] = np.tile(estimator.initial_states, (runs, 1))
        bank["x0"][:] = bank["x"]
        bank["P"][:] = config.P0
        kept = {"bank": bank, "structs": [bank_struct], "dims": dims}
        target.filter, target.layer = self.filter, self.layer
        target.detection, target.load_steps = self.detection, self.load_steps
        target.runs, target.members = runs, n
        target.bank = bank_struct[0]
        if estimator.change_detection is not None:
            dims["mnekf_detector"] = detector_dims(estimator.change_detection, config, n, runs)
            kept["detector"], detector = state_struct("mnekf_detector", dims["mnekf_detector"])
            target.detector = detector[0]
            kept["structs"].append(detector)
        if config.load_steps is not None:
            dims["mnekf_loads"] = loads_dims(config.load_steps, runs * n, s, estimator.change_detection is not None)
            kept["loads"], loads = state_struct("mnekf_loads", dims["mnekf_loads"])
            target.loads = loads[0]
            kept["structs"].append(loads)
        if config.adjusts_torque:
            dims["mnekf_inputs"] = {"runs": runs, "delay": config.delay}
            kept["inputs"], inputs = state_struct("mnekf_inputs", dims["mnekf_inputs"])
            target.inputs = inputs[0]
            kept["structs"].append(inputs)
        target.resets.count, target.resets.next = len(self.reset_samples), 0
        target.resets.samples = ffi.cast("int *", ffi.from_buffer(self.reset_samples))
        target.resets.masks = ffi.cast("unsigned char *", ffi.from_buffer(self.reset_masks))
        target.sample, target.found_at, target.failed = 0, -1, -1
        return kept

    def image(self) -> "KernelImage":
        """The kernel's view of this estimator at sample 0, one run: its settings structs and
        its state's arrays at their start (what an embedded export writes as constants)."""
        kept = self._estimator(ffi.new("mnekf_estimator *"), 1)
        parts = {"mnekf_bank": "bank", "mnekf_detector": "detector", "mnekf_loads": "loads", "mnekf_inputs": "inputs"}
        return KernelImage(filter=self.filter, layer=self.layer,
                           detection=None if self.detection == ffi.NULL else self.detection,
                           load_steps=None if self.load_steps == ffi.NULL else self.load_steps,
                           state={struct: (dims, kept[parts[struct]]) for struct, dims in kept["dims"].items()},
                           published=len(self.estimator.member_labels))

    # -- online -----------------------------------------------------------------

    def restart(self) -> None:
        """The online estimator at sample 0 (its buffers are owned here, its struct points at them)."""
        self.record = Record(1, self.n, self.states)
        online = ffi.new("mnekf_online *")
        self.state = self._estimator(online.estimator, 1)
        self.arrays = self.state["bank"]
        online.record = self.record.struct[0]
        online.published = len(self.estimator.member_labels)
        self.window = self._window()  # kept: the struct only points at it
        online.window = self.window
        online.filled = self.monitor.rows_filled
        self.online = online
        self._block = self.record.block
        self.step = self._stepper()

    @property
    def sample(self) -> int:
        return self.online.estimator.sample

    def _window(self):
        """The kernel's ``mnekf_window`` on the innovation monitor's buffers: the step writes
        each sample's innovations there itself, the monitor hears of them once a window."""
        self.monitor = self.estimator.innovation_monitor
        nu, S = self.monitor.window_buffers
        window = ffi.new("mnekf_window *")
        window.window, window.members = nu.shape
        window.nu, window.S = buffer("nu", nu, nu.shape), buffer("S", S, S.shape)
        return window

    def sync_monitor(self) -> None:
        """Tell the innovation monitor of the samples written into its window so far."""
        self.monitor.written(self.sample)

    def _status(self, status: int) -> None:
        """What a step's non-zero status asks: close the innovation window, or a divergence."""
        if status == lib.MNEKF_WINDOW_FULL:
            self.monitor.written(self.sample)
        else:
            self._diverged(status)

    def _diverged(self, status: int):
        sample = self.sample
        raise FilterDivergedError(self.estimator.member_names[self.online.estimator.failed], sample,
                                  sample * self.estimator.config.Ts, REASONS[status])

    def _stepper(self):
        """``step(u, y)``: one sample (resets due included), the estimate after its
        measurement update. Everything it touches is bound once: per sample, the C call,
        and the estimate's copy, nothing looked up (the kernel writes the innovations into
        the monitor's window itself)."""
        online, advance, block = self.online, lib.mnekf_online_step, self._block
        estimate, handle = estimates_from_blocks(self.n, self.states), self._status
        report = self._reporter()
        if report is None:
            def step(u: float, y: float) -> Estimate:
                status = advance(online, u, y)
                if status:
                    handle(status)
                return estimate(block.copy())

            return step

        def step_reporting(u: float, y: float) -> Estimate:
            status = advance(online, u, y)
            if status:
                handle(status)
            report()
            return estimate(block.copy())

        return step_reporting

    def _reporter(self):
        """A function that hands the change the last sample detected (if any) to the estimator
        and tells the innovation test of a load step found, or None with neither to report."""
        state, estimator = self.online.estimator, self.estimator
        detecting, finding = estimator.change_detection is not None, estimator.config.load_steps is not None
        if not detecting and not finding:
            return None
        flag = self.state["detector"]["detected"] if detecting else None
        T2_before = self.state["detector"]["T2_before"] if detecting else None
        window = estimator.config.load_steps.window if finding else None

        def report() -> None:
            if flag is not None and flag[0]:
                estimator._detected(state.sample - 1, int(flag[0]), float(T2_before[0]))  # STOPPED, REOPENED too
            if finding and state.found_at == state.sample - 1:  # a struct field: cheaper than an array
                leave_out_step(estimator.innovation_monitor, state.sample - 1, window)

        return report

    def last_estimate(self) -> Estimate | None:
        """The estimate of the last online sample (a copy), or None before the first."""
        return Estimate.from_block(self._block.copy(), self.n, self.states) if self.sample else None

    def reset(self, indices) -> None:
        mask = np.zeros(self.n, dtype=np.uint8)
        mask[indices] = 1
        self.sync_monitor()  # before the estimator restarts its test at this sample
        lib.mnekf_reset(ffi.addressof(self.online, "estimator"), ffi.cast("unsigned char *", ffi.from_buffer(mask)))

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

        def write_reporting(u: float, y: float) -> None:
            status = row(online, u, y, p_out)
            if status:
                handle(status)
            report()

        return write_reporting

    # -- replay -----------------------------------------------------------------

    def run(self, u: np.ndarray, y: np.ndarray) -> tuple[Trajectory, int, int, int]:
        """Replay ``(N, R)`` arrays; returns the trajectory, the samples done, the status
        and the flat index of a failed filter."""
        N, runs = y.shape
        n, s = self.n, self.states
        out = Trajectory(x=np.empty((N, runs, s)), T2=np.empty((N, runs)), members=np.empty((N, runs, n, s)),
                         P_diag=np.empty((N, runs, n, s)), weights=np.empty((N, runs, n)),
                         scores=np.empty((N, runs, n)), innovations=np.empty((N, runs, n)))
        record = Record(runs, n, s, arrays={f: getattr(out, f) for f in ESTIMATE_PARTS})
        estimator = ffi.new("mnekf_estimator *")
        kept = self._estimator(estimator, runs)
        u = np.ascontiguousarray(u, dtype=float)
        y = np.ascontiguousarray(y, dtype=float)
        series = ffi.new("mnekf_series *")
        series.N = N
        series.u, series.y = buffer("u", u, (N, runs), writable=False), buffer("y", y, (N, runs), writable=False)
        series.record = record.struct[0]
        changes = None
        if self.estimator.change_detection is not None:
            changes = np.zeros((N, runs))
            series.changes = buffer("changes", changes, (N, runs))
        done = lib.mnekf_run(estimator, series, self.status)
        del kept
        if changes is not None:
            out = Trajectory(*(getattr(out, f) for f in ESTIMATE_PARTS), changes=changes.astype(int))
        return out, done, self.status[0], estimator.failed
