"""Progress on stderr (cosim.progress): tqdm's bar on a terminal, plain lines in a log."""

from __future__ import annotations

import re

from cosim import progress
from cosim.progress import Progress
import pytest

from scenario_support import base_scenario, write
from test_newcomer import cosim

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run


def test_a_terminal_gets_tqdms_bar(capsys):
    bar = Progress(3, "claims", True, unit="cases")
    for _ in range(3):
        bar.advance()
    err = capsys.readouterr().err
    assert "claims: 100%" in err and "3/3" in err and "cases" in err


def test_a_log_gets_a_line_every_few_seconds_and_no_carriage_return(capsys, monkeypatch):
    monkeypatch.setattr(progress, "LINE_EVERY_S", 0.0)  # every update is "a few seconds later"
    lines = Progress(10, "test4", None, unit="samples", announce=False)  # pytest's stderr is not a terminal
    lines.update_to(4)
    lines.update_to(10)
    err = capsys.readouterr().err
    assert "\r" not in err
    found = err.splitlines()
    assert len(found) == 2 and all(re.fullmatch(r"test4: (4|10)/10 samples, +\d+\.\d s left", f) for f in found), found
    Progress(10, "quiet", False).update_to(10)
    assert capsys.readouterr().err == ""


def test_a_short_run_into_a_log_is_not_littered(tmp_path):
    write(tmp_path / "s.yaml", base_scenario(duration=0.5))
    completed = cosim("run", tmp_path / "s.yaml", "--out", tmp_path / "out", "--no-figures")
    assert completed.returncode == 0, completed.stderr
    assert "samples" not in completed.stderr and "\r" not in completed.stderr
