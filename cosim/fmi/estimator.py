"""An estimator FMU in place of an in-process estimator.

:class:`FmuEstimator` has the estimators' reporting interface (labels, columns, a row
writer, ``step`` and ``run``), so the master records and scores it like any estimator.
It expects the variables of ``cosim export-estimator``'s FMUs (native or Python-driven):
inputs ``me``, ``w1`` and ``NEKFi.reset``, a parameter ``Ts``, outputs ``fused.w1 ..
fused.T2`` and ``NEKFi.w1 .. NEKFi.T2, NEKFi.weight, NEKFi.score`` (with ``fused.Tc`` and
``NEKFi.Tc`` after the T2s when it identifies the shaft, and then a parameter ``T1``; with
``change``, ``change_onset`` and ``change_T2_before`` when it detects changes). One ``doStep`` of
``Ts`` is one sample: the inputs set before it are the sample, the outputs after it are
that sample's estimate.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from estimators import ESTIMATE_PARTS, Change, ChangeDetection, Estimate, EstimatorConfigError, FilterDivergedError
from estimators import REOPENED, Reopening, Reporting, Trajectory, chains, estimate_fields, last_sample_flag
from estimators import member_fields, sample_at

from .runtime import FmuRuntime, PlantError


class FmuEstimator(Reporting):
    kind = "FMU"
    backend = "fmu"

    def __init__(self, path: Path, name: str, Ts: float, parameters: dict, resets=()):
        self.path, self.name, self.Ts = Path(path), name, Ts
        self.parameters = dict(parameters)
        self.resets = tuple(resets)
        if not self.path.exists():
            raise EstimatorConfigError("fmu", f"an existing estimator FMU file, {self.path} not found", str(self.path))
        try:
            self.runtime = FmuRuntime(self.path, name)
        except PlantError as exc:
            raise EstimatorConfigError("fmu", f"an estimator FMU: {exc}", str(self.path)) from None
        try:
            self._bind()
        except BaseException:
            self.runtime.close()
            raise

    def _bind(self) -> None:
        variables = self.runtime.variables
        self.n = 0
        while f"NEKF{self.n + 1}.T2" in variables:
            self.n += 1
        self._identified = ("T1",) * ("fused.T1" in variables) + ("T2",) + ("Tc",) * ("fused.Tc" in variables)
        self._detects = "change" in variables
        fused = [f"fused.{f}" for f in estimate_fields(self._identified)]
        members = [f"NEKF{i + 1}.{f}" for i in range(self.n) for f in member_fields(self._identified)]
        change = ["change"] * self._detects  # after the members' columns, as the estimators' .change
        wanted = ["me", "w1", "Ts", *fused, *members, *change, *(f"NEKF{i + 1}.reset" for i in range(self.n))]
        if self._detects:
            wanted += ["change_onset", "change_T2_before"]
        if self.joint:
            wanted.append("T1")
        missing = [v for v in wanted if v not in variables]
        if missing or self.n == 0:
            raise EstimatorConfigError("fmu", f"an estimator FMU with the variables of cosim export-estimator; "
                                              f"{self.path.name} lacks {', '.join(missing) or 'its members'}",
                                       str(self.path))
        for reset in self.resets:
            if any(not 1 <= f <= self.n for f in reset.filters):
                raise EstimatorConfigError("resets", f"filter numbers from 1 to {self.n}", list(reset.filters))
        unknown = [p for p in self.parameters if p not in variables or variables[p].causality != "parameter"]
        if unknown:
            raise EstimatorConfigError("parameters", f"parameters of {self.path.name}", unknown)
        try:
            self.runtime.initialise({"Ts": self.Ts, **self.parameters}, {})
        except PlantError as exc:
            raise EstimatorConfigError("parameters", f"values the FMU accepts ({exc})", self.parameters) from None
        self._inputs = self.runtime.references(["me", "w1"], "input")
        self._reset_refs = self.runtime.references([f"NEKF{i + 1}.reset" for i in range(self.n)], "input")
        self._outputs = self.runtime.references(fused + members + change, "output")
        self._change_refs = (self.runtime.references(["change_onset", "change_T2_before"], "output")
                             if self._detects else None)
        self.changes: list[Change] = []  # read off the FMU's change outputs
        self.reopenings: list[Reopening] = []  # likewise (change = -1)
        self.detection_stopped = None  # the FMU does not publish a stop
        self._T1 = float(self.runtime.get(self.runtime.references(["T1"], "parameter"))[0]) if self.joint else None
        # how the FMU chains its detections (a third-party FMU without the parameter: the default's)
        confirm = (float(self.runtime.get(self.runtime.references(["changes.confirm"], "parameter"))[0])
                   if "changes.confirm" in variables else ChangeDetection().confirm)
        self._confirm = max(1, int(round(confirm / self.Ts)))
        self._schedule = {}
        for reset in self.resets:
            self._schedule.setdefault(sample_at(reset.time, self.Ts), set()).update(f - 1 for f in reset.filters)
        self._sample = 0
        self._resetting = False

    @property
    def member_labels(self) -> list[str]:
        return [f"{self.name}.NEKF{i + 1}" for i in range(self.n)]

    @property
    def identified(self) -> tuple[str, ...]:
        return self._identified

    @property
    def detects_changes(self) -> bool:
        return self._detects

    @property
    def change_flag(self) -> float:
        return last_sample_flag(self.changes, self.reopenings, (self._sample - 1) * self.Ts, self.Ts)

    def change_chains(self) -> list[list[Change]]:
        return chains(self.changes, self._confirm, self.Ts)

    @property
    def assumed_T1(self) -> float:
        return self._T1

    # -- stepping ---------------------------------------------------------------

    def _advance(self, u: float, y: float) -> list[float]:
        k = self._sample
        due = self._schedule.get(k)
        try:
            if due or self._resetting:  # a reset is a pulse: high for its sample, low after
                self.runtime.set(self._reset_refs, [1.0 if i in (due or ()) else 0.0 for i in range(self.n)], "reset")
                self._resetting = bool(due)
            self.runtime.set(self._inputs, [u, y])
            self.runtime.do_step(k * self.Ts, self.Ts)
            values = self.runtime.get(self._outputs)
            if self._detects and values[-1] > 0.5:
                onset, T2_before = self.runtime.get(self._change_refs)
                self.changes.append(Change(time=k * self.Ts, onset=float(onset), T2_before=float(T2_before)))
            elif self._detects and values[-1] < -0.5:
                _, T2_before = self.runtime.get(self._change_refs)
                self.reopenings.append(Reopening(time=k * self.Ts, T2_before=float(T2_before)))
        except PlantError as exc:
            raise FilterDivergedError(self.name, k, k * self.Ts, f"the estimator FMU failed: {exc}") from None
        self._sample += 1
        return values

    def row_writer(self, out: np.ndarray):
        if out.shape != (len(self.columns),):
            raise ValueError(f"out: expected shape ({len(self.columns)},), got {out.shape}")

        def write(u: float, y: float) -> None:
            out[:] = self._advance(u, y)

        return write

    def step(self, u: float, y: float) -> Estimate:
        values = np.asarray(self._advance(u, y))
        joint, motor = int(self.joint), int("T1" in self._identified)
        extra = joint + motor
        width = 7 + extra  # a member's columns
        fused, members = values[:5 + extra], values[5 + extra:5 + extra + self.n * width].reshape(self.n, width)

        def state(columns):  # the columns' T2 (Tc, T1) as the state's 1/T2 (psi, 1/T1)
            theta = 1.0 / columns[..., 4:5]
            inverse_T1 = 1.0 / columns[..., 5 + extra - 1:5 + extra] if motor else 1.0 / self._T1
            parts = [columns[..., :4], theta] + ([(inverse_T1 + theta) / columns[..., 5:6]] if joint else [])
            return np.concatenate(parts + ([inverse_T1] if motor else []), axis=-1)

        nan = np.full(self.n, math.nan)
        return Estimate(state(fused), float(fused[4]), state(members), np.full((self.n, 5 + extra), math.nan),
                        members[:, 5 + extra].copy(), members[:, 6 + extra].copy(), nan)

    def run(self, u, y) -> Trajectory:
        """Replay ``(N,)`` arrays (or ``(N, R)``, run after run) on a fresh instance of the FMU."""
        u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
        if u.shape != y.shape or u.ndim not in (1, 2):
            raise EstimatorConfigError("u, y", "two arrays of the same shape (N,) or (N, R)", (u.shape, y.shape))
        if u.ndim == 2:
            runs = [self.run(u[:, r], y[:, r]) for r in range(u.shape[1])]
            changes = np.stack([t.changes for t in runs], axis=1) if self._detects else None
            return Trajectory(*(np.stack([getattr(t, f) for t in runs], axis=1) for f in ESTIMATE_PARTS),
                              changes=changes)
        fresh = FmuEstimator(self.path, self.name, self.Ts, self.parameters, self.resets)
        try:
            estimates = [fresh.step(u[k], y[k]) for k in range(len(u))]
        finally:
            fresh.close()
        changes = None
        if self._detects:  # the samples re-run + 1 at each detection, from the FMU's onset output
            changes = np.zeros(len(u), dtype=int)
            for change in fresh.changes:
                k = round(change.time / self.Ts)
                changes[k] = k - round(change.onset / self.Ts) + 1
            for reopening in fresh.reopenings:
                changes[round(reopening.time / self.Ts)] = REOPENED
        return Trajectory(*(np.stack([np.asarray(getattr(e, f)) for e in estimates]) for f in ESTIMATE_PARTS),
                          changes=changes)

    def close(self) -> None:
        self.runtime.close()
