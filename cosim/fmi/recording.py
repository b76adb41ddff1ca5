"""A recorded measurement replayed in place of the plant FMU.

Readable formats: CSV with a header row; MAT files with one variable per column; and MAT
files as dSPACE ControlDesk writes them, one struct whose ``X.Data`` is the time and whose
``Y(i).Name`` / ``Y(i).Data`` are the signals (a signal is found by its full name or by its
last path segment, ``Model Root/Plant/w1`` as ``w1``, where that is unambiguous).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROLES = ("time", "me", "w1", "w1_measured", "w2", "ms", "mL", "T2")
REQUIRED = ("time", "me", "w1")


class MissingColumn(KeyError):
    """A column the scenario maps is not in the recording; ``available`` lists those that are."""

    def __init__(self, role: str, column: str, available: list[str]):
        super().__init__(column)
        self.role, self.column, self.available = role, column, available

    def __str__(self) -> str:
        shown = ", ".join(self.available[:30]) + (" ..." if len(self.available) > 30 else "")
        return f"expected a column {self.column!r} (role {self.role}) in the recording; it has {shown}"


@dataclass
class Recording:
    """A replayed measurement: columns by role (``time``, ``me``, ``w1``, optionally the
    measured ``w1_measured`` and the true ``w2``, ``ms``, ``mL`` and ``T2``)."""

    columns: dict[str, np.ndarray]

    @classmethod
    def read(cls, path: Path, names: dict[str, str]) -> "Recording":
        """Read a CSV or MAT file; ``names`` maps roles to column names. A role given in
        ``names``, and the required ``time``, ``me``, ``w1``, must exist (MissingColumn)."""
        table = read_table(Path(path))
        columns = {}
        for role in ROLES:
            column = names.get(role, role)
            if column in table:
                columns[role] = table[column]
            elif role in names or role in REQUIRED:
                raise MissingColumn(role, column, list(table))
        lengths = {len(v) for v in columns.values()}
        if len(lengths) != 1:
            raise ValueError("the columns have different lengths")
        rows = lengths.pop()
        if rows < 2:
            raise ValueError(f"expected at least two samples (rows of data), the file has {rows}")
        for role, values in columns.items():
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:  # a gap or an overflow in a log: said where, not replayed as a number
                raise ValueError(f"column {names.get(role, role)!r} has a value that is not a finite number "
                                 f"(row {bad[0] + 1} of the data, {values[bad[0]]!r})")
        back = np.flatnonzero(np.diff(columns["time"]) <= 0)
        if back.size:
            k = back[0]
            raise ValueError(f"column {names.get('time', 'time')!r}: expected increasing times, row {k + 2} of the "
                             f"data ({float(columns['time'][k + 1])!r} s) does not come after row {k + 1} "
                             f"({float(columns['time'][k])!r} s)")
        return cls(columns)


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Every numeric column of a recording by name."""
    if path.suffix.lower() != ".mat":
        import pandas as pd

        frame = pd.read_csv(path)
        return {str(c).strip(): frame[c].to_numpy(dtype=float) for c in frame.columns}
    import scipy.io

    raw = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    variables = {k: v for k, v in raw.items() if not k.startswith("__")}
    for value in variables.values():
        if hasattr(value, "X") and hasattr(value, "Y"):
            return _controldesk(value)
    return {k: np.asarray(v, dtype=float).reshape(-1) for k, v in variables.items()
            if isinstance(v, np.ndarray) and v.dtype.kind in "fiu"}


def _controldesk(record) -> dict[str, np.ndarray]:
    """The ControlDesk layout: ``X.Data`` the time (under ``time`` and ``X.Name``), each
    ``Y(i)`` a signal under its ``Name`` and, where unique, its last path segment."""
    raster = np.atleast_1d(record.X)[0]
    time = np.asarray(raster.Data, dtype=float).reshape(-1)
    table = {"time": time}
    if getattr(raster, "Name", None):
        table.setdefault(str(raster.Name), time)
    signals = [(str(y.Name), np.asarray(y.Data, dtype=float).reshape(-1)) for y in np.atleast_1d(record.Y)]
    short: dict[str, list[np.ndarray]] = {}
    for name, data in signals:
        table[name] = data
        short.setdefault(name.replace('"', "").split("/")[-1].strip(), []).append(data)
    for name, found in short.items():
        if len(found) == 1:
            table.setdefault(name, found[0])
    return table
