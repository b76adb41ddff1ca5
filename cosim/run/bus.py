"""The signal bus and the recorded row, as arrays with names resolved once.

The bus is one float array with a slot per named value: the scenario's signals, the
FMUs' outputs under their bus names, the truth (``w1 w2 ms mL T2 me``) and every
estimator's fused estimate ``NAME.w1 ... NAME.T2``. Every slot starts at 0.0: a value
published later in a step than it is read (an FMU later in ``order``, an estimate fed to
an FMU) reads 0.0 before its first publication.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class Bus:
    """Names of the bus and their slots; the values live in the run's array."""

    def __init__(self):
        self.slots: dict[str, int] = {}

    def add(self, name: str) -> int:
        """The slot of ``name``, created on its first publication."""
        return self.slots.setdefault(name, len(self.slots))

    def __contains__(self, name: str) -> bool:
        return name in self.slots

    def __len__(self) -> int:
        return len(self.slots)

    def names(self) -> list[str]:
        return sorted(self.slots)

    def available(self) -> str:
        """The names on the bus, for an error message."""
        return ", ".join(self.names()) or "(none)"


@dataclass
class Layout:
    """The recorded columns: ``time``, then groups added in order, each a slice of the row."""

    columns: list[str] = field(default_factory=lambda: ["time"])

    def add(self, names) -> slice:
        start = len(self.columns)
        self.columns.extend(names)
        return slice(start, len(self.columns))


def as_slice(indices) -> slice | np.ndarray:
    """``indices`` as a slice where they are consecutive and ascending, else as an index
    array: a copy through a slice costs about a third of one through an index array, and
    the loop copies between the bus and the row several times a sample."""
    array = np.asarray(indices, dtype=int).reshape(-1)
    if not array.size:
        return slice(0, 0)
    first = int(array[0])
    if first >= 0 and np.array_equal(array, np.arange(first, first + array.size)):
        return slice(first, first + array.size)
    return array
