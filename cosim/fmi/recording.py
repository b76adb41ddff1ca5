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
    def read(cls, path: Path, names: dict[str, str], limit: float = np.inf) -> "Recording":
        """Read a CSV or MAT file; ``names`` maps roles to column names. A role given in
        ``names``, and the required ``time``, ``me``, ``w1``, must exist (MissingColumn). A
        signal (every role but ``time`` and ``T2``) beyond ``±limit`` is an error at its row."""
        table, unusable = read_table(Path(path))
        columns = {}
        for role in ROLES:
            column = names.get(role, role)
            if column in table:
                columns[role] = table[column]
            elif column in unusable and (role in names or role in REQUIRED):
                raise ValueError(f"column {column!r} (role {role}): {unusable[column]}")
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
                                 f"(row {bad[0] + 1} of the data, {float(values[bad[0]])!r})")
        for role, values in columns.items():
            beyond = np.flatnonzero(np.abs(values) > limit) if role not in ("time", "T2") else ()
            if len(beyond):  # a spike of a logger, or a column in other units than pu
                raise ValueError(f"column {names.get(role, role)!r} has a value beyond ±{limit:g} pu (row "
                                 f"{beyond[0] + 1} of the data, {float(values[beyond[0]]):.6g}): expected per-unit "
                                 "signals; remove the spike, or convert the column to pu")
        back = np.flatnonzero(np.diff(columns["time"]) <= 0)
        if back.size:
            k = back[0]
            raise ValueError(f"column {names.get('time', 'time')!r}: expected increasing times, row {k + 2} of the "
                             f"data ({float(columns['time'][k + 1])!r} s) does not come after row {k + 1} "
                             f"({float(columns['time'][k])!r} s)")
        return cls(columns)


def read_table(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Every numeric column of a recording by name, and why each other column is not one (a
    cell of text, a matrix), for the columns a scenario maps to say so."""
    if path.suffix.lower() != ".mat":
        return _csv(path)
    import scipy.io

    try:
        raw = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:  # scipy reads MAT files up to version 7, not 7.3 (HDF5)
        raise ValueError("a MATLAB 7.3 (HDF5) file, which scipy cannot read: save it with save(..., '-v7')") from None
    except (ValueError, TypeError, OSError) as exc:
        raise ValueError(f"not a MAT file that scipy can read ({exc}); a CSV file is read under a .csv name") from None
    variables = {k: v for k, v in raw.items() if not k.startswith("__")}
    for value in variables.values():
        if hasattr(value, "X") and hasattr(value, "Y"):
            return _controldesk(value), {}
    table, unusable = {}, {}
    for name, value in variables.items():
        if not (isinstance(value, np.ndarray) and value.dtype.kind in "fiu"):
            continue
        if value.ndim > 1 and sorted(value.shape)[-2] > 1:  # a vector stored as a row or a column is one
            unusable[name] = (f"a {' × '.join(map(str, value.shape))} matrix; expected one variable per signal "
                              "(a vector)")
        else:
            table[name] = np.asarray(value, dtype=float).reshape(-1)
    return table, unusable


def _csv(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """A CSV file with a header row, separated by commas, semicolons or tabs (the one its header
    uses most)."""
    import pandas as pd

    with open(path, encoding="utf-8", errors="replace") as handle:
        header = handle.readline()
    separator = max((",", ";", "\t"), key=header.count)
    frame = pd.read_csv(path, sep=separator)
    table, unusable = {}, {}
    for column in frame.columns:
        name = str(column).strip()
        values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float)
        text = np.flatnonzero(frame[column].notna().to_numpy() & np.isnan(values))
        if not text.size:  # (an empty cell is NaN, and said as not finite where the column is used)
            table[name] = values
            continue
        k = int(text[0])
        units = " (a units row under the header? remove it)" if k == 0 and text.size == 1 else ""
        unusable[name] = f"row {k + 1} of the data is not a number ({frame[column].iloc[k]!r}){units}"
    return table, unusable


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
