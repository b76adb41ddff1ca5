"""Signal sources of a scenario: speed references and load torques as functions of time.

Every source evaluates a whole array of sample times at once (``values(t)``), so the
master computes them chunk by chunk. The input of an FMU is held over each
communication step (zero-order hold), so a source is only ever sampled at t_k.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Constant:
    value: float

    def values(self, t: np.ndarray) -> np.ndarray:
        return np.full(np.shape(t), float(self.value))


@dataclass(frozen=True)
class Steps:
    """Piecewise constant: ``initial`` before the first step, then ``v_i`` from ``t_i`` on."""

    times: tuple[float, ...]
    levels: tuple[float, ...]
    initial: float = 0.0

    def values(self, t: np.ndarray) -> np.ndarray:
        index = np.searchsorted(np.asarray(self.times), t, side="right")
        return np.concatenate([[self.initial], self.levels])[index]


@dataclass(frozen=True)
class Table:
    """Piecewise linear through ``(t_i, v_i)``, held constant outside the table."""

    times: tuple[float, ...]
    levels: tuple[float, ...]

    def values(self, t: np.ndarray) -> np.ndarray:
        return np.interp(t, self.times, self.levels)


@dataclass(frozen=True)
class Ramp:
    """``offset`` until ``start``, then rising by ``slope`` per second until ``stop``."""

    slope: float
    start: float = 0.0
    stop: float = np.inf
    offset: float = 0.0

    def values(self, t: np.ndarray) -> np.ndarray:
        return self.offset + self.slope * (np.clip(t, self.start, self.stop) - self.start)


@dataclass(frozen=True)
class Reversal:
    """Periodic speed reversals: 0 until ``start``, then +A for half a period and -A for the
    other half, each change of sign a linear ramp of ``ramp_time`` (0: a step); after
    ``cycles`` full periods (if given) the signal returns to 0 over one ramp."""

    amplitude: float
    period: float
    start: float = 0.0
    ramp_time: float = 0.0
    cycles: float | None = None

    def values(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        A, half, ramp = self.amplitude, self.period / 2, self.ramp_time
        local = t - self.start
        phase = np.mod(local, self.period)
        if ramp > 0:
            # trapezoid: ramp up from the previous level over the first `ramp` of each half
            first = np.where(phase < half, phase, phase - half)
            sign = np.where(phase < half, 1.0, -1.0)
            previous = np.where(local < half, 0.0, -sign * A)
            level = sign * A
            frac = np.clip(first / ramp, 0.0, 1.0)
            value = previous + (level - previous) * frac
        else:
            value = np.where(phase < half, A, -A)
        value = np.where(local < 0, 0.0, value)
        if self.cycles is not None:
            end = self.cycles * self.period
            after = local - end
            last = -A if self.cycles % 1 == 0 else A
            tail = last * (1 - np.clip(after / ramp, 0, 1)) if ramp > 0 else 0.0 * after
            value = np.where(after >= 0, tail, value)
        return value


@dataclass(frozen=True)
class Csv:
    """A column of a CSV file against its time column, linear or previous-value interpolation."""

    times: np.ndarray
    levels: np.ndarray
    interpolation: str = "linear"

    @classmethod
    def read(cls, file: Path, time_column: str, value_column: str, interpolation: str) -> "Csv":
        import pandas as pd

        frame = pd.read_csv(file)
        for column in (time_column, value_column):
            if column not in frame.columns:
                raise KeyError(column)
        times = frame[time_column].to_numpy(dtype=float)
        values = frame[value_column].to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"column {value_column!r} has a value that is not a finite number "
                             f"(row {bad[0] + 1} of the data, {values[bad[0]]!r})")
        if times.size < 1 or np.any(np.diff(times) < 0) or not np.all(np.isfinite(times)):
            raise ValueError("the time column must be finite and non-decreasing")
        return cls(times, values, interpolation)

    def values(self, t: np.ndarray) -> np.ndarray:
        if self.interpolation == "previous":
            index = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 1)
            return self.levels[index]
        return np.interp(t, self.times, self.levels)


_BUILDERS = {
    "constant": lambda spec, base: Constant(spec.value),
    "external": lambda spec, base: Constant(spec.start),  # the system FMU's host sets it instead
    "steps": lambda spec, base: Steps(tuple(t for t, _ in spec.steps), tuple(v for _, v in spec.steps), spec.initial),
    "table": lambda spec, base: Table(tuple(t for t, _ in spec.points), tuple(v for _, v in spec.points)),
    "ramp": lambda spec, base: Ramp(spec.slope, spec.start, spec.stop, spec.offset),
    "reversal": lambda spec, base: Reversal(spec.amplitude, spec.period, spec.start, spec.ramp_time, spec.cycles),
    "csv": lambda spec, base: Csv.read(base / spec.file, spec.time_column, spec.value_column, spec.interpolation),
}


def build_signal(spec, base: Path):
    """The source of a scenario's signal spec; CSV files are relative to ``base``."""
    return _BUILDERS[spec.type](spec, base)
