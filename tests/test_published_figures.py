"""The figures the README and the docs quote are what the findings scripts last wrote
(``tests/findings/published.py``): a table or a number edited by hand, or left behind when a
script's output changed, fails here with its file and line."""

from __future__ import annotations

import json
import sys

import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "tests" / "findings"))

from published import FINDINGS, Quote, Stale, parse, quotes, render_table  # noqa: E402

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run

QUOTES = quotes()


@pytest.mark.parametrize("quote", QUOTES, ids=[f"{q.path.name}:{q.line}" for q in QUOTES])
def test_a_quoted_figure_is_what_its_script_wrote(quote):
    try:
        quote.check()
    except Stale as error:
        pytest.fail(str(error), pytrace=False)


def test_every_table_after_a_findings_command_is_a_recorded_one():
    """A Markdown table within the paragraph after ``tests/findings/...`` is a marked block,
    so that no findings table is pasted by hand."""
    pasted = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        if FINDINGS in path.parents:
            continue
        lines = path.read_text(encoding="utf-8").split("\n")
        for i, line in enumerate(lines):
            starts = line.startswith("|") and not lines[i - 1].startswith(("|", "<!-- findings"))
            paragraph = []
            for before in reversed(lines[max(0, i - 8):i - 1]):  # the prose just above, back to a blank line
                if not before.strip() or before.startswith("|"):
                    break
                paragraph.append(before)
            if starts and "python tests/findings/" in " ".join(paragraph):
                pasted.append(f"{path.relative_to(ROOT)}:{i + 1}: {line[:60]}")
    assert not pasted, "tables to mark (tests/findings/published.py):\n" + "\n".join(pasted)


def test_every_record_is_whole_and_says_what_wrote_it():
    records = sorted(FINDINGS.glob("*.json"))
    assert records
    for path in records:
        record = json.loads(path.read_text(encoding="utf-8"))
        assert record["command"].startswith("python tests/findings/"), path
        markdown = (path.with_suffix(".md")).read_text(encoding="utf-8")
        assert markdown.startswith(f"<!-- written by `{record['command']}` at "), path
        assert parse(markdown.split("\n", 2)[2]) == {"tables": record["tables"], "notes": record["notes"]}, path


def test_a_changed_cell_and_a_number_not_in_its_row_are_found(tmp_path, monkeypatch):
    """The check itself: a table whose cell differs from the record, and a quoted number that
    its row does not hold, are stale; the same quotes of what the record holds pass."""
    import published

    monkeypatch.setattr(published, "FINDINGS", tmp_path)
    printed = "Intro line: 7 of 9.\n\n| case | runs | worst |\n|---|---|---|\n| a | 12 | 1.5 % |\n| b | 3 | -0.4 % |\n"
    published.write_record("demo", "python tests/findings/demo.py", printed)
    table = render_table(parse(printed)["tables"][0])
    good = [Quote(ROOT / "README.md", 1, "demo", "t1", "\n" + table + "\n"),
            Quote(ROOT / "README.md", 1, "demo", "t1 | b | worst", "−0.4 %"),
            Quote(ROOT / "README.md", 1, "demo", "t1 | a", "12 runs, 1.5 % at worst"),
            Quote(ROOT / "README.md", 1, "demo", "n1", "7 of 9")]
    for quote in good:
        quote.check()
    bad = [Quote(ROOT / "README.md", 1, "demo", "t1", "\n" + table.replace("12", "13") + "\n"),
           Quote(ROOT / "README.md", 1, "demo", "t1 | b | worst", "0.5 %"),
           Quote(ROOT / "README.md", 1, "demo", "t1 | c", "3"),
           Quote(ROOT / "README.md", 1, "demo", "n2", "7"),
           Quote(ROOT / "README.md", 1, "missing", "t1", "7")]
    for quote in bad:
        with pytest.raises(Stale):
            quote.check()
