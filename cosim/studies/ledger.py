"""The ledger of a sweep: one row per case, appended as cases finish, in one of two forms.

``sweep.csv``
    A row written as each case finishes; at the end the file is rewritten in case order, a
    failed row replaced by a later success of the same case.
``sweep/`` (Parquet parts)
    Rows gathered into ``part-NNNNNN.parquet`` files of up to :data:`PART_ROWS` rows (or what
    :data:`PART_SECONDS` brought), each written whole and then listed, row by row, in the
    append-only ``sweep/index.csv`` (``case,case_id,status,part,row``). Nothing is rewritten:
    which row stands for a case is read from the index (:func:`read_results`).

A rerun reads the finished cases (from the CSV, or from the index alone) and skips them; a
case that failed is a row with its error (and is run again next time).
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import time
from array import array
from pathlib import Path
from typing import Literal

import numpy as np

from ..progress import Progress
from ..shipped import install_extra
from ..run import metrics as metrics_module
from .study import Case, Study

FIXED_COLUMNS = ("case", "case_id", "status", "path", "error")


def metric_columns(labels: list[str]) -> list[str]:
    """``<label>.<variable>``: each estimator's (and member's) error of Eq. (15) in each variable."""
    return [f"{label}.{v}" for label in labels for v in metrics_module.VARIABLES]


def header(study: Study, labels: list[str]) -> list[str]:
    return list(FIXED_COLUMNS) + list(dict.fromkeys(list(study.axes) + [k for c in study.cases for k in c])) + \
        metric_columns(labels)


def finished_cases(csv_path: Path, columns: list[str]) -> tuple[tuple[list[int], list[str]], str]:
    """The case numbers and ids of the rows with status ``ok`` of an existing ledger with this
    header, and what was done to the file (empty when nothing). Read row by row: a ledger of
    10⁶ rows costs its ids, not its text.

    A ledger with another header (another study, or this one with an axis added) cannot be
    continued: it is kept aside as ``sweep.csv.previous-N``, never deleted. A last line cut
    short (the sweep killed while writing it) is dropped: that case runs again.
    """
    if not csv_path.exists():
        return ([], []), ""
    with open(csv_path, newline="") as handle:
        old_header = next(csv.reader(handle), None)
    if old_header != columns:
        aside = _aside(csv_path)
        return ([], []), f"{csv_path.name} had other columns (another study?): kept aside as {aside.name}"
    note = ""
    if _cut_short(csv_path):  # killed in the middle of a row
        note = f"the last row of {csv_path.name} was cut short: dropped, its case runs again"
    numbers, ids, malformed = [], [], 0
    for row in _rows(csv_path):
        if not _well_formed(row, columns):  # edited by hand, or another program wrote into it
            malformed += 1
        elif row[2] == "ok":
            numbers.append(int(row[0]))
            ids.append(row[1])
    if malformed:
        aside = _aside(csv_path, copy=True)
        temporary = csv_path.with_suffix(".csv.part")
        with open(temporary, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(columns)
            writer.writerows(row for row in _rows(aside) if _well_formed(row, columns))
        temporary.replace(csv_path)
        note = "; ".join(filter(None, [note, f"{malformed} malformed rows of {csv_path.name} dropped (the file as it "
                                             f"was is kept as {aside.name}); a case they stood for runs again"]))
    return (numbers, ids), note


def _rows(csv_path: Path):
    """The rows of a ledger after its header, one at a time."""
    with open(csv_path, newline="", errors="replace") as handle:
        reader = csv.reader(handle)
        next(reader, None)
        yield from reader


def _cut_short(csv_path: Path) -> bool:
    """Drop a last line without its end (the sweep killed while writing it); whether there was one."""
    with open(csv_path, "rb+") as handle:
        end = handle.seek(0, 2)
        if end == 0:
            return False
        handle.seek(end - 1)
        if handle.read(1) == b"\n":
            return False
        position = end
        while position > 0:  # back to the last line's end, a block at a time
            start = max(0, position - 65536)
            handle.seek(start)
            block = handle.read(position - start)
            newline = block.rfind(b"\n")
            if newline >= 0:
                handle.truncate(start + newline + 1)
                return True
            position = start
        handle.truncate(0)
        return True


def _well_formed(row: list[str], columns: list[str]) -> bool:
    """A row this ledger could have written: one field per column, a case number, a status."""
    if len(row) != len(columns):
        return False
    record = dict(zip(columns, row))
    return record["case"].isdigit() and record["status"] in ("ok", "error")


def _aside(csv_path: Path, copy: bool = False) -> Path:
    """``sweep.csv.previous-N`` (the first N free): the ledger moved (or copied) there, never deleted."""
    import shutil

    n = 1
    while csv_path.with_name(f"{csv_path.name}.previous-{n}").exists():
        n += 1
    aside = csv_path.with_name(f"{csv_path.name}.previous-{n}")
    shutil.copyfile(csv_path, aside) if copy else csv_path.rename(aside)
    return aside


class Ledger:
    """Appends one row per finished case to ``sweep.csv`` and counts the failures."""

    def __init__(self, csv_path: Path, columns: list[str], progress: Progress):
        self.csv_path, self.columns, self.progress = csv_path, columns, progress
        self.failed = 0
        new_file = not csv_path.exists()
        self._handle = open(csv_path, "a", newline="")
        self._writer = csv.DictWriter(self._handle, fieldnames=columns)
        if new_file:
            self._writer.writeheader()
            self._handle.flush()

    def emit(self, case: Case, status: str, path: str, error: str = "", absolute: dict | None = None) -> None:
        self.failed += status != "ok"
        self._writer.writerow(self._row(case, status, path, error, absolute or {}))
        self._handle.flush()
        self.progress.advance()

    def _row(self, case: Case, status: str, path: str, error: str, absolute: dict) -> dict:
        row = {c: "" for c in self.columns}
        row.update(case=case.index, case_id=case.case_id, status=status, path=path, error=error)
        for key, value in case.values.items():
            row[key] = json.dumps(value) if isinstance(value, (list, dict)) else value
        for label, errors in absolute.items():
            for variable, value in errors.items():
                key = f"{label}.{variable}"
                if key in row and value is not None:
                    row[key] = repr(value)
        return row

    def close(self) -> None:
        self._handle.close()
        self._rewrite_sorted()

    def _rewrite_sorted(self) -> None:
        """The rows in case order, a case that failed before and succeeded now keeping its new
        row (of one case's rows: the last with status ok, else the first). Each row is read
        again where it lies in the file (:func:`_records`), so that the memory is a few numbers
        per row, not the rows."""
        numbers, ids, ok, starts, ends = array("q"), [], bytearray(), array("q"), array("q")
        with open(self.csv_path, "rb") as handle:
            records = _records(handle)
            head = next(records, None)
            for start, end, record in records:
                number, case_id, status = record.split(b",", 3)[:3]
                numbers.append(int(number))
                ids.append(case_id)
                ok.append(status == b"ok")
                starts.append(start)
                ends.append(end)
            if head is None:
                return
            chosen = _latest(np.frombuffer(numbers, dtype=np.int64), np.array(ids, dtype=bytes),
                             np.frombuffer(ok, dtype=bool))
            temporary = self.csv_path.with_suffix(".csv.part")
            with open(temporary, "w", newline="") as out:
                writer = csv.writer(out)
                writer.writerow(self.columns)
                for i in chosen.tolist():  # parsed and written again: as the writer writes it, whatever an editor did
                    handle.seek(starts[i])
                    writer.writerows(csv.reader(io.StringIO(handle.read(ends[i] - starts[i]).decode(errors="replace"),
                                                            newline="")))
        temporary.replace(self.csv_path)


def _records(handle):
    """``(start, end, bytes)`` of each record of a CSV file opened in binary: its lines up to
    one that closes every quote opened (a quoted field may hold line ends; a quote in a field
    is written twice, so a record ends where the count of quotes is even)."""
    position, start, quotes, parts = 0, 0, 0, []
    for line in handle:
        parts.append(line)
        quotes += line.count(b'"')
        position += len(line)
        if quotes % 2 == 0:
            yield start, position, b"".join(parts)
            start, quotes, parts = position, 0, []


def _latest(numbers: np.ndarray, ids: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """The row kept of each case id (its last row with status ok, else its first), in case
    order, cases of one number in the order their ids first appear."""
    if not len(ids):
        return np.zeros(0, dtype=np.int64)
    position = np.arange(len(ids))
    score = np.where(ok, len(ids) + position, -position)  # the last ok row, else the first row
    by_id = np.lexsort((score, ids))
    last_of_id = np.r_[ids[by_id][1:] != ids[by_id][:-1], True]
    kept = by_id[last_of_id]
    first_seen = np.lexsort((position, ids))[np.r_[True, ids[by_id][1:] != ids[by_id][:-1]]]
    return kept[np.lexsort((first_seen, numbers[kept]))]


# -- Parquet parts ---------------------------------------------------------------------------

# ``outputs.results: auto`` writes Parquet parts for a study of more than this many cases: the
# size the CSV ledger was measured at end to end (the claims map over 22 seeds, 101,376 cases,
# docs "Benchmarks"), past which its resume re-reads and its end re-sorts hundreds of MB (the
# claims map's rows are 3.3 kB each; an index row about 36 bytes). Below it the CSV, as before
# (one file any tool opens).
PARQUET_ABOVE = 100_000
# A part holds up to a wave's cases (sweep.WAVE_CASES) ...
PART_ROWS = 4096
# ... or what the last minute finished (slow co-simulations): a kill loses at most that.
PART_SECONDS = 60.0
PARTS_FOLDER = "sweep"
INDEX_COLUMNS = ["case", "case_id", "status", "part", "row"]


def results_format(requested: Literal["auto", "csv", "parquet"], cases: int, folder: Path) -> tuple[str, str]:
    """``"csv"`` or ``"parquet"`` for ``outputs.results``, and a note for the output. ``auto``
    keeps the form of an existing ledger in ``folder`` (a resume continues it), else Parquet
    above :data:`PARQUET_ABOVE` cases where pyarrow is installed."""
    parquet_available = importlib.util.find_spec("pyarrow") is not None
    if requested == "parquet" and not parquet_available:
        raise ValueError(f"outputs.results: parquet needs pyarrow: {install_extra('parquet')}")
    if requested != "auto":
        return requested, ""
    if (folder / PARTS_FOLDER / "index.csv").exists():
        if not parquet_available:
            raise ValueError(f"outputs.results: {folder / PARTS_FOLDER} holds an earlier run's Parquet parts; to resume "
                             f"it {install_extra('parquet')}, or set results: csv to start again in sweep.csv")
        return "parquet", ""
    if (folder / "sweep.csv").exists() or cases <= PARQUET_ABOVE:
        return "csv", ""
    if not parquet_available:
        return "csv", (f"{cases:,} cases to sweep.csv; with pyarrow ({install_extra('parquet')}) they would go to "
                       "Parquet parts")
    return "parquet", ""


def column_types(columns: list[str], axis_values: dict[str, list], labels: list[str]):
    """The Parquet type of each column: an axis whose values are all integers int64, all
    numbers float64, all booleans bool, else text (lists and mappings as JSON, as in the CSV);
    the metrics float64 (empty: null)."""
    import pyarrow as pa

    def axis_type(values):
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            return pa.bool_()
        if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            return pa.int64()
        if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            return pa.float64()
        return pa.string()

    metrics = set(metric_columns(labels))
    fixed = {"case": pa.int64(), "case_id": pa.string(), "status": pa.string(), "path": pa.string(),
             "error": pa.string()}
    return pa.schema([(c, fixed[c] if c in fixed else pa.float64() if c in metrics else axis_type(axis_values[c]))
                      for c in columns])


def finished_parts(parts: Path, columns: list[str]) -> tuple[tuple[list[int], list[str]], str]:
    """As :func:`finished_cases`, from ``sweep/index.csv`` alone (no part is opened). Parts of
    another header are moved aside with their folder (``sweep.previous-N``); a part written but
    not yet listed (the sweep killed between the two) and a part cut short are removed: they
    are this ledger's own files and the index does not count them, so their cases run again."""
    index = parts / "index.csv"
    if not index.exists():
        return ([], []), ""
    saved = parts / "columns.json"
    if not saved.exists() or json.loads(saved.read_text()) != columns:
        aside = _aside(parts)
        return ([], []), f"{parts.name}/ had other columns (another study?): kept aside as {aside.name}/"
    note = "the last line of sweep/index.csv was cut short: dropped, its case runs again" if _cut_short(index) else ""
    numbers, ids, listed = [], [], set()
    for row in _rows(index):
        if len(row) != len(INDEX_COLUMNS) or not row[0].isdigit() or not row[3].isdigit():
            continue
        listed.add(int(row[3]))
        if row[2] == "ok":
            numbers.append(int(row[0]))
            ids.append(row[1])
    for stray in [*parts.glob("part-*.parquet.partial"),
                  *(p for p in parts.glob("part-*.parquet") if _part_number(p) not in listed)]:
        stray.unlink()
    return (numbers, ids), note


def _part_number(path: Path) -> int:
    return int(path.name.split(".")[0].split("-")[1])


class PartsLedger:
    """Gathers finished cases into Parquet parts under ``sweep/`` and lists each part's rows in
    ``sweep/index.csv`` once the part is whole (module docstring); counts the failures."""

    def __init__(self, parts: Path, columns: list[str], schema, progress: Progress):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._pa, self._pq = pa, pq
        self.parts, self.columns, self.schema, self.progress = parts, columns, schema, progress
        self.failed = 0
        self._text = {field.name for field in schema if field.type == pa.string()}  # written as the CSV has them
        self._columns = set(schema.names)
        parts.mkdir(exist_ok=True)
        saved = parts / "columns.json"
        if not saved.exists():
            saved.write_text(json.dumps(columns) + "\n")
        index = parts / "index.csv"
        new_index = not index.exists()
        self._index = open(index, "a", newline="")
        self._writer = csv.writer(self._index)
        if new_index:
            self._writer.writerow(INDEX_COLUMNS)
            self._index.flush()
        self._next = 1 + max((_part_number(p) for p in parts.glob("part-*.parquet")), default=0)
        self._rows: list[dict] = []
        self._since = time.monotonic()

    def emit(self, case: Case, status: str, path: str, error: str = "", absolute: dict | None = None) -> None:
        self.failed += status != "ok"
        row = {"case": case.index, "case_id": case.case_id, "status": status, "path": path, "error": error}
        for key, value in case.values.items():
            row[key] = (json.dumps(value) if isinstance(value, (list, dict)) else str(value)) \
                if key in self._text else value
        for label, errors in (absolute or {}).items():
            for variable, value in errors.items():
                if f"{label}.{variable}" in self._columns:
                    row[f"{label}.{variable}"] = value
        self._rows.append(row)
        self.progress.advance()
        if len(self._rows) >= PART_ROWS or time.monotonic() - self._since >= PART_SECONDS:
            self._write_part()

    def _write_part(self) -> None:
        """The rows gathered so far as the next part, written to a temporary name and renamed
        whole; then listed in the index (a kill in between leaves a part the next run removes)."""
        self._since = time.monotonic()
        if not self._rows:
            return
        name = f"part-{self._next:06d}.parquet"
        table = self._pa.Table.from_pylist(self._rows, schema=self.schema)
        partial = self.parts / f"{name}.partial"
        self._pq.write_table(table, partial)
        partial.replace(self.parts / name)
        self._writer.writerows([row["case"], row["case_id"], row["status"], self._next, i]
                               for i, row in enumerate(self._rows))
        self._index.flush()
        self._next += 1
        self._rows = []

    def close(self) -> None:
        self._write_part()
        self._index.close()


def _parts_of(path: Path) -> Path:
    """The folder of Parquet parts ``path`` names: itself (``sweep/``) or its ``sweep/``."""
    return path if (path / "index.csv").exists() else path / PARTS_FOLDER


def result_columns(path: str | Path) -> list[str]:
    """The columns of a sweep's rows at ``path`` (found as :func:`read_results` finds them),
    from the CSV's header or the parts' ``columns.json``: no row is read."""
    path = Path(path)
    parts = _parts_of(path)
    if (parts / "columns.json").exists():
        return json.loads((parts / "columns.json").read_text())
    with open(path if path.is_file() else path / "sweep.csv", newline="") as handle:
        return next(csv.reader(handle), [])


def read_results(path: str | Path, columns: list[str] | None = None):
    """A sweep's rows as a pandas DataFrame in case order, one row per case (its latest ok
    row, else its first), from ``path``: a results folder, its ``sweep.csv`` or its ``sweep/``
    parts. Of the parts only ``columns`` are read (default all), one part at a time."""
    import pandas as pd

    path = Path(path)
    parts = _parts_of(path)
    if not (parts / "index.csv").exists():
        csv_path = path if path.is_file() else path / "sweep.csv"
        return pd.read_csv(csv_path, usecols=columns)
    import pyarrow.parquet as pq

    index = pd.read_csv(parts / "index.csv", dtype={"case_id": str, "status": str})
    chosen = index.iloc[_latest(index["case"].to_numpy(np.int64), index["case_id"].to_numpy().astype("S"),
                                (index["status"] == "ok").to_numpy())]
    if not len(chosen):
        return pd.DataFrame(columns=columns or json.loads((parts / "columns.json").read_text()))
    frames, in_part = [], chosen["part"].to_numpy()
    for part, rows in chosen.groupby("part", sort=True):  # a group keeps the case order
        frame = pq.read_table(parts / f"part-{part:06d}.parquet", columns=columns).take(rows["row"].to_numpy())
        frame = frame.to_pandas()
        frame.index = np.flatnonzero(in_part == part)
        frames.append(frame)
    return pd.concat(frames).sort_index()
