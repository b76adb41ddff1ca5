"""What the findings scripts last printed, kept where the docs can quote it, and the check that they do.

    python tests/findings/identification.py --bench   # any findings command writes docs/findings/<name>.{md,json}
    python tests/findings/published.py                # copies those tables into the docs' marked blocks,
                                                      # lists every quoted figure that no longer matches

Each findings script runs its ``main`` inside :func:`recorded`: what it prints still goes to the
terminal, and when the command finishes (not when it fails or is interrupted: an earlier complete
record is never replaced by a partial one) it is written to ``docs/findings/<name>.md`` as printed
and to ``docs/findings/<name>.json`` parsed — the command, the commit it ran at, each Markdown table
as a header and rows of cells, and every other printed line as a note. ``<name>`` is the script's
name and its arguments, e.g. ``changes--joint``.

The README and the docs quote those records through markers, HTML comments that neither GitHub
nor the site shows:

- a whole table, copied by this command and compared by ``tests/test_published_figures.py``::

      <!-- findings changes--joint t1 -->
      | change of T2 | runs | ... |
      <!-- /findings -->

- a figure in a sentence, ``<!-- findings NAME ITEM -->quoted text<!-- /findings -->`` where ITEM
  is ``tN`` (table N), ``tN | ROW`` (its row whose first cell is ROW, or whose first cells joined
  by ", " are), ``tN | ROW | COLUMN`` (the cell under the header that starts with COLUMN) or
  ``nN`` (the N-th note line). The quoted text passes when every number in it is one of the
  numbers of that item at the precision quoted (118.6 may be quoted "119"); a figure the script
  no longer prints fails the test with the file, the line and what the record says.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FINDINGS = ROOT / "docs" / "findings"
QUOTING = ("README.md", "docs")  # where figures are quoted: the README and every page under docs/

MARKER = re.compile(r"<!-- findings (?P<name>[\w.+-]+) (?P<item>[^>]*?) -->(?P<text>.*?)<!-- /findings -->", re.S)
NUMBER = re.compile(r"\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def record_name(script: str, argv: list[str]) -> str:
    """The record's name: the script's stem and its arguments, ``changes.py --joint`` -> ``changes--joint``."""
    return Path(script).stem + "".join(re.sub(r"[^\w.+-]", "_", a if a.startswith("-") else "-" + a) for a in argv)


@contextlib.contextmanager
def recorded(script: str, argv: list[str] | None = None):
    """Print as usual; when the block completes, write what was printed as the command's record."""
    argv = sys.argv[1:] if argv is None else argv
    printed = io.StringIO()
    tee = _Tee(sys.stdout, printed)
    with contextlib.redirect_stdout(tee):
        yield
    command = " ".join(["python", str(Path(script).resolve().relative_to(ROOT)), *argv])
    write_record(record_name(script, argv), command, printed.getvalue())


class _Tee(io.TextIOBase):
    def __init__(self, *streams):
        self.streams = streams

    def write(self, text: str) -> int:
        for stream in self.streams:
            stream.write(text)
        return len(text)

    def flush(self) -> None:
        for stream in self.streams:
            stream.flush()


def write_record(name: str, command: str, printed: str) -> None:
    """Write ``docs/findings/<name>.md`` (as printed) and ``.json`` (parsed), each whole or not at all."""
    FINDINGS.mkdir(exist_ok=True)
    record = {"command": command, "commit": _commit(), **parse(printed)}
    markdown = f"<!-- written by `{command}` at {record['commit']}; do not edit -->\n\n{printed.strip()}\n"
    for suffix, text in ((".md", markdown), (".json", as_json(record))):
        target = FINDINGS / f"{name}{suffix}"
        staging = target.with_suffix(suffix + ".partial")
        staging.write_text(text, encoding="utf-8")
        os.replace(staging, target)


def as_json(record: dict) -> str:
    """The record as JSON with each header and row on one line (a diff shows the cells that moved)."""
    text = json.dumps(record, indent=1, ensure_ascii=False)
    strings = r'"(?:[^"\\]|\\.)*"'
    return re.sub(rf"\[\s*\n\s*({strings}(?:,\s*\n\s*{strings})*)\s*\n\s*\]",
                  lambda m: "[" + re.sub(r",\s*\n\s*", ", ", m[1]) + "]", text) + "\n"


def _commit() -> str:
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    # the records are what the commands write, not what they run: another fresh record is no change
    changed = git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)docs/findings")
    return commit + ("+changes" if changed else "")


def parse(printed: str) -> dict:
    """Markdown tables as header and rows of cells; every other non-empty line as a note."""
    tables, notes, rows = [], [], None
    for line in printed.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if rows is None:
                rows = [cells]
            elif not set("".join(cells)) <= set("-: "):
                rows.append(cells)
            continue
        if rows is not None:
            tables.append({"header": rows[0], "rows": rows[1:]})
            rows = None
        if line.strip():
            notes.append(line.strip())
    if rows is not None:
        tables.append({"header": rows[0], "rows": rows[1:]})
    return {"tables": tables, "notes": notes}


def render_table(table: dict) -> str:
    """A recorded table as the Markdown the script printed."""
    def row(cells):
        return "| " + " | ".join(cells) + " |"

    return "\n".join([row(table["header"]), "|" + "---|" * len(table["header"]), *map(row, table["rows"])])


class Stale(Exception):
    """A quoted figure or table that is not what its record says."""


@dataclass(frozen=True)
class Quote:
    path: Path
    line: int
    name: str
    item: str
    text: str

    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}: <!-- findings {self.name} {self.item} -->"

    def expected(self) -> str:
        """What the record holds for this marker (the table's Markdown, or the item's text)."""
        path = FINDINGS / f"{self.name}.json"
        if not path.is_file():
            raise Stale(f"{self.where()}: no record {path.name} in docs/findings; run the findings command that "
                        "writes it")
        record = json.loads(path.read_text(encoding="utf-8"))
        parts = [p.strip() for p in self.item.split("|")]
        kind, index = parts[0][:1], parts[0][1:]
        items = record["tables"] if kind == "t" else record["notes"] if kind == "n" else None
        if items is None or not index.isdigit() or not 1 <= int(index) <= len(items):
            raise Stale(f"{self.where()}: expected t1..t{len(record['tables'])} or n1..n{len(record['notes'])} "
                        f"of {record['command']}")
        item = items[int(index) - 1]
        if kind == "n":
            return item
        if len(parts) == 1:
            return render_table(item)
        # a row by its first cell, or by its first cells joined with ", " where the first repeats
        rows = [r for r in item["rows"] if any(", ".join(r[:n]) == parts[1] for n in range(1, len(r) + 1))]
        if not rows:
            raise Stale(f"{self.where()}: no row {parts[1]!r}; the rows are {[r[0] for r in item['rows']]}")
        if len(parts) == 2:
            return " | ".join(rows[0])
        columns = [i for i, h in enumerate(item["header"]) if h.startswith(parts[2])]
        if len(columns) != 1:
            raise Stale(f"{self.where()}: {len(columns)} columns start with {parts[2]!r}; the header is "
                        f"{item['header']}")
        return rows[0][columns[0]]

    def check(self) -> None:
        expected = self.expected()
        if self.is_table():
            if self.text.strip() != expected:
                raise Stale(f"{self.where()}: the table is not what {self.name}.md holds; "
                            "run python tests/findings/published.py")
            return
        have = [float(n) for n in numbers(expected)]
        missing = [n for n in numbers(self.text) if not any(rounds_to(x, n) for x in have)]
        if missing or not numbers(self.text):
            shown = expected if len(expected) < 300 else expected[:300] + " ..."
            raise Stale(f"{self.where()}: quotes {self.text.strip()!r}, the record has {shown!r}")

    def is_table(self) -> bool:
        """A block that copies a whole table (its text a Markdown table), not a figure in a sentence."""
        return self.text.strip().startswith("|")


def rounds_to(value: float, quoted: str) -> bool:
    """Whether ``value`` is ``quoted`` at the precision it is quoted with (118.6 is "119", not "118")."""
    if "e" in quoted:
        return math.isclose(value, float(quoted), rel_tol=1e-9)
    half = 0.5 * 10.0 ** -len(quoted.partition(".")[2])
    return abs(value - float(quoted)) <= half * (1 + 1e-9)


def numbers(text: str) -> list[str]:
    """The numbers of a text, signs and the typographic minus left aside, so "−0.4 %" matches "-0.4"."""
    return NUMBER.findall(text.replace("\u2212", "-"))


def quotes() -> list[Quote]:
    """Every marker in the README and the docs (the records themselves left aside)."""
    files = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").rglob("*.md") if FINDINGS not in p.parents)]
    found = []
    for path in files:
        text = path.read_text(encoding="utf-8")
        for m in MARKER.finditer(text):
            found.append(Quote(path, text.count("\n", 0, m.start()) + 1, m["name"], m["item"].strip(), m["text"]))
    return found


def sync() -> list[str]:
    """Copy every recorded table into its marked block; return the quoted figures that are stale."""
    stale = []
    for path in {q.path for q in quotes()}:
        text = path.read_text(encoding="utf-8")

        def replace(m):
            quote = Quote(path, 0, m["name"], m["item"].strip(), m["text"])
            if not quote.is_table():
                return m[0]
            try:
                table = quote.expected()
            except Stale:
                return m[0]
            return f"<!-- findings {m['name']} {m['item'].strip()} -->\n{table}\n<!-- /findings -->"

        new = MARKER.sub(replace, text)
        if new != text:
            path.write_text(new, encoding="utf-8")
    for quote in quotes():
        try:
            quote.check()
        except Stale as error:
            stale.append(str(error))
    return stale


if __name__ == "__main__":
    problems = sync()
    print("\n".join(problems) or "every quoted figure is what its record says")
    sys.exit(1 if problems else 0)
