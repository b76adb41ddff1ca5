"""Chunked recording of a run to disk, and the formats written from it.

Rows are collected in a fixed-size buffer and appended to a raw float64 file when the
buffer is full, so a run of any length records with constant memory. At the end the
raw file is read back in chunks (:class:`RawTable`) and converted to CSV, Parquet (row
groups) and MAT (a few columns per pass, one variable per column), then deleted; the
metrics are accumulated over the same chunks.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from .textformat import csv_rows


class Recorder:
    """Append rows of ``len(columns)`` floats; ``rows`` counts what has been recorded."""

    def __init__(self, path: Path, columns: list[str], chunk: int = 8192):
        self.path = Path(path)
        self.columns = list(columns)
        self.width = len(self.columns)
        self.chunk = max(1, int(chunk))
        self._buffer = np.empty((self.chunk, self.width))
        self._filled = 0
        self.rows = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")

    def append(self, row: np.ndarray) -> None:
        self._buffer[self._filled] = row
        self._filled += 1
        self.rows += 1
        if self._filled == self.chunk:
            self.flush()

    def flush(self) -> None:
        if self._filled:
            self._file.write(self._buffer[: self._filled].tobytes())
            self._filled = 0
        self._file.flush()

    def abandon(self) -> None:
        """Close after a failed write (a full disk): what reached the file stays, nothing more is tried."""
        try:
            self._file.close()
        except OSError:
            pass

    def close(self) -> "RawTable":
        """Flush and return the recording for reading back."""
        self.flush()
        self._file.close()
        return RawTable(self.path, self.rows, self.columns)


class RawTable:
    """The raw recording, read in chunks so that reading it needs bounded memory."""

    def __init__(self, path: Path, rows: int, columns: list[str]):
        self.path, self.rows, self.columns = Path(path), rows, list(columns)
        self.width = len(self.columns)

    def __len__(self) -> int:
        return self.rows

    def chunks(self, size: int = 65536):
        """Successive blocks ``(m, width)`` of rows."""
        with open(self.path, "rb") as handle:
            for _ in range(0, self.rows, size):
                block = np.fromfile(handle, dtype=np.float64, count=size * self.width)
                yield block.reshape(-1, self.width)

    def last_row(self) -> np.ndarray:
        """The last recorded row, read on its own."""
        with open(self.path, "rb") as handle:
            handle.seek((self.rows - 1) * self.width * 8)
            return np.fromfile(handle, dtype=np.float64, count=self.width)

    def load(self) -> np.ndarray:
        return np.fromfile(self.path, dtype=np.float64, count=self.rows * self.width).reshape(self.rows, self.width)

    def columns_of(self, indices: list[int], size: int = 65536) -> np.ndarray:
        """Whole columns ``(rows, len(indices))``, gathered chunk by chunk."""
        out = np.empty((self.rows, len(indices)))
        start = 0
        for block in self.chunks(size):
            out[start:start + len(block)] = block[:, indices]
            start += len(block)
        return out

    def strided(self, every: int, size: int = 65536) -> np.ndarray:
        """Every ``every``-th row (for plots)."""
        parts, offset = [], 0
        for block in self.chunks(size):
            first = (-offset) % every
            parts.append(block[first::every].copy())  # a copy: a view would keep the whole block alive
            offset += len(block)
        return np.concatenate(parts) if parts else np.empty((0, self.width))


def write_csv(path: Path, columns: list[str], data: RawTable) -> None:
    """Every value with 17 significant digits (``%.17g``, round-trip exact); a NaN is an
    empty field. Formatted block by block (:func:`cosim.run.textformat.csv_rows`, in C
    when built), so the memory stays flat however long the run."""
    with open(path, "wb") as handle:
        handle.write((",".join(columns) + "\n").encode("utf-8"))
        for block in data.chunks(8192):
            handle.write(csv_rows(block))


def write_parquet(path: Path, columns: list[str], data: RawTable) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([(c, pa.float64()) for c in columns])
    with pq.ParquetWriter(path, schema) as writer:
        for block in data.chunks():
            writer.write_table(pa.Table.from_arrays([pa.array(block[:, i]) for i in range(len(columns))], schema=schema))


def mat_name(column: str) -> str:
    """A MATLAB variable name for a column (``MNEKF.NEKF1.T2`` -> ``MNEKF_NEKF1_T2``)."""
    name = re.sub(r"[^0-9A-Za-z_]", "_", column)
    if not name or not name[0].isalpha():
        name = "v_" + name
    return name[:63]


# The columns gathered in one pass over the recording: 8 MiB keeps the memory of a long run
# flat (an hour at 5 ms is 5.8 MB a column, so one a pass; 64 MiB put 100 MiB on its peak,
# bench_run_loop.py) while a run of minutes is read in a few passes instead of one per column.
MAT_PASS_BYTES = 8 * 2**20


def write_mat(path: Path, columns: list[str], data: RawTable, per_pass: int | None = None) -> None:
    """MAT v5, one variable per column, plus ``column_names``.

    A MAT variable is written whole, so the columns are gathered from the recording, as many
    per pass as fit in ``MAT_PASS_BYTES`` (six minutes at 5 ms: 0.58 MB a column, thirteen a
    pass; an hour: one).
    """
    from scipy.io.matlab._mio5 import MatFile5Writer

    if per_pass is None:
        per_pass = max(1, MAT_PASS_BYTES // max(8 * len(data), 1))

    names, seen = [], set()
    for i, column in enumerate(columns):
        name = mat_name(column)
        while name in seen:
            name = name[:60] + f"_{i}"
        seen.add(name)
        names.append(name)
    with open(path, "wb") as handle:
        writer = MatFile5Writer(handle, oned_as="column")
        writer.put_variables({"column_names": np.array(columns, dtype=object)}, write_header=True)
        for first in range(0, len(columns), per_pass):
            indices = list(range(first, min(first + per_pass, len(columns))))
            block = data.columns_of(indices)
            for j, i in enumerate(indices):
                writer.put_variables({names[i]: np.ascontiguousarray(block[:, j])}, write_header=False)


def write_formats(folder: Path, columns: list[str], data: RawTable, formats: list[str]) -> list[str]:
    """Write ``timeseries.<fmt>`` for each format; returns what could not be written and why."""
    problems = []
    for fmt in formats:
        target = folder / f"timeseries.{fmt}"
        try:
            if fmt == "csv":
                write_csv(target, columns, data)
            elif fmt == "parquet":
                write_parquet(target, columns, data)
            elif fmt == "mat":
                write_mat(target, columns, data)
        except ImportError as exc:
            problems.append(f"timeseries.{fmt} not written: {exc.name} is not installed (pip install pyarrow)")
        except OSError as exc:
            problems.append(f"timeseries.{fmt} not written: {exc}")
    return problems


def remove(path: Path) -> None:
    try:
        os.remove(path)
    except FileNotFoundError:
        pass
