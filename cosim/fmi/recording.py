"""A recorded measurement replayed in place of the plant FMU."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROLES = ("time", "me", "w1", "w2", "ms", "mL", "T2")


@dataclass
class Recording:
    """A replayed measurement: columns by role (``time``, ``me``, ``w1``, optionally the true
    ``w2``, ``ms``, ``mL`` and ``T2``)."""

    columns: dict[str, np.ndarray]

    @classmethod
    def read(cls, path: Path, names: dict[str, str]) -> "Recording":
        """Read a CSV (header row) or MAT file; ``names`` maps roles to column names."""
        path = Path(path)
        if path.suffix.lower() == ".mat":
            import scipy.io

            raw = scipy.io.loadmat(path, squeeze_me=True)
            table = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in raw.items()
                     if not k.startswith("__") and np.asarray(v).dtype.kind in "fiu"}
        else:
            import pandas as pd

            frame = pd.read_csv(path)
            table = {c: frame[c].to_numpy(dtype=float) for c in frame.columns}
        columns = {}
        for role in ROLES:
            column = names.get(role, role)
            if column in table:
                columns[role] = table[column]
            elif role in ("time", "me", "w1"):
                raise KeyError(column)
        lengths = {len(v) for v in columns.values()}
        if len(lengths) != 1:
            raise ValueError("the columns have different lengths")
        for role, values in columns.items():
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:  # a gap or an overflow in a log: said where, not replayed as a number
                raise ValueError(f"column {names.get(role, role)!r} has a value that is not a finite number "
                                 f"(row {bad[0] + 1} of the data, {values[bad[0]]!r})")
        return cls(columns)
