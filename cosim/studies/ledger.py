"""The ledger of a sweep: ``sweep.csv``, one row per case, appended as cases finish.

A rerun reads the rows with status ``ok`` and skips those cases; a case that failed is a
row with its error (and is run again next time). At the end the file is rewritten in
case order, a failed row replaced by a later success of the same case.
"""

from __future__ import annotations

import csv
import io
import json
from array import array
from pathlib import Path

import numpy as np

from ..progress import Progress
from ..run import metrics as metrics_module
from .study import Case, Study

FIXED_COLUMNS = ("case", "case_id", "status", "path", "error")


def header(study: Study, labels: list[str]) -> list[str]:
    metrics = [f"{label}.{v}" for label in labels for v in metrics_module.VARIABLES]
    return list(FIXED_COLUMNS) + list(dict.fromkeys(list(study.axes) + [k for c in study.cases for k in c])) + metrics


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
