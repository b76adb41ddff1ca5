"""The second interpreter that does a command's report while the command computes
(``cosim.second_process``): an answer, the job's own error, a process that failed."""

from __future__ import annotations

import subprocess
import sys

import pytest

from cosim.second_process import SecondProcess, SecondProcessError

WORKER = """
import sys
from cosim.second_process import serve

def work(job):
    if job["x"] < 0:
        raise ValueError("x is negative")
    if job["x"] == 0:
        sys.exit(3)
    return {"y": 2 * job["x"]}

serve(lambda: print("a library's chatter"), work, expected=(ValueError,))
"""


def started(tmp_path) -> SecondProcess:
    # built directly rather than by SecondProcess.started, which is None on a one-core machine
    (tmp_path / "worker.py").write_text(WORKER)
    return SecondProcess(subprocess.Popen([sys.executable, str(tmp_path / "worker.py")], stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))


def test_the_answer_is_the_last_line_of_json(tmp_path):
    process = started(tmp_path)
    process.submit({"x": 2})
    assert process.result() == {"y": 4}


@pytest.mark.parametrize("job, reported, why", [({"x": -1}, True, "x is negative"),  # the job's own error
                                                ({"x": 0}, False, "exit status 3"),  # ended without an answer
                                                ({}, False, "KeyError: 'x'")])  # a traceback: its last line
def test_no_answer_is_an_error_that_says_why(tmp_path, job, reported, why):
    process = started(tmp_path)
    process.submit(job)
    with pytest.raises(SecondProcessError) as info:
        process.result()
    assert info.value.reported is reported and str(info.value) == why

