"""The ledger of a sweep: ``sweep.csv``, one row per case, appended as cases finish.

A rerun reads the rows with status ``ok`` and skips those cases; a case that failed is a
row with its error (and is run again next time). At the end the file is rewritten in
case order, a failed row replaced by a later success of the same case.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from ..progress import Progress
from ..run import metrics as metrics_module
from .study import Case, Study

FIXED_COLUMNS = ("case", "case_id", "status", "path", "error")


def header(study: Study, labels: list[str]) -> list[str]:
    metrics = [f"{label}.{v}" for label in labels for v in metrics_module.VARIABLES]
    return list(FIXED_COLUMNS) + list(dict.fromkeys(list(study.axes) + [k for c in study.cases for k in c])) + metrics


def finished_cases(csv_path: Path, columns: list[str]) -> tuple[dict[str, dict], str]:
    """The rows with status ``ok`` of an existing ledger with this header, by case id, and
    what was done to the file (empty when nothing).

    A ledger with another header (another study, or this one with an axis added) cannot be
    continued: it is kept aside as ``sweep.csv.previous-N``, never deleted. A last line cut
    short (the sweep killed while writing it) is dropped: that case runs again.
    """
    if not csv_path.exists():
        return {}, ""
    with open(csv_path, newline="") as handle:
        old_header = next(csv.reader(handle), None)
    if old_header != columns:
        aside = _aside(csv_path)
        return {}, f"{csv_path.name} had other columns (another study?): kept aside as {aside.name}"
    text = csv_path.read_text(errors="replace")
    note = ""
    if text and not text.endswith("\n"):  # killed in the middle of a row
        csv_path.write_text(text[: text.rfind("\n") + 1])
        note = f"the last row of {csv_path.name} was cut short: dropped, its case runs again"
    with open(csv_path, newline="", errors="replace") as handle:
        rows = list(csv.reader(handle))[1:]
    good = [row for row in rows if _well_formed(row, columns)]
    if len(good) < len(rows):  # edited by hand, or another program wrote into it
        aside = _aside(csv_path, copy=True)
        with open(csv_path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(columns)
            writer.writerows(good)
        note = "; ".join(filter(None, [note, f"{len(rows) - len(good)} malformed rows of {csv_path.name} dropped "
                                             f"(the file as it was is kept as {aside.name}); a case they stood for runs again"]))
    return {r["case_id"]: r for r in (dict(zip(columns, row)) for row in good) if r["status"] == "ok"}, note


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
        with open(self.csv_path, newline="") as handle:
            rows = list(csv.DictReader(handle))
        latest = {}
        for row in rows:  # a case that failed before and succeeded now keeps the new row
            if row["case_id"] not in latest or row["status"] == "ok":
                latest[row["case_id"]] = row
        ordered = sorted(latest.values(), key=lambda r: int(r["case"]))
        temporary = self.csv_path.with_suffix(".csv.part")
        with open(temporary, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(ordered)
        temporary.replace(self.csv_path)
