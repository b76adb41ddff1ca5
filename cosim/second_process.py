"""A second interpreter that imports what a job needs while this one works, then does the job.

Drawing figures and writing reports needs matplotlib and pandas, whose imports alone cost a
short command a second; neither is needed until the results are in. A :class:`SecondProcess`
is started at the beginning of a command (``python -m <module>``): it imports those libraries
while this process computes, then reads one job from its standard input (a line of JSON),
does it and answers with one line of JSON. On a machine with one core there is nothing to
overlap, and the caller does the job in its own process (:meth:`SecondProcess.started` is
None there).

The module's side is :func:`serve`: ``prepare()`` (the imports), then ``work(job)`` -> a dict
for the answer; an exception of the kinds the work declares expected becomes
``{"error": message}`` and exit status 1, any other is a traceback on standard error.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Callable


class SecondProcessError(RuntimeError):
    """The second process did not do its job. ``reported``: the job's own expected error (the
    message is the job's), else the process failed (its last line on standard error)."""

    def __init__(self, message: str, reported: bool):
        super().__init__(message)
        self.reported = reported


class SecondProcess:
    """:meth:`started` early, :meth:`submit` the job when its inputs are complete,
    :meth:`result` for the answer; :meth:`cancel` ends it unused (a command that failed)."""

    def __init__(self, process: subprocess.Popen):
        self._process = process

    @staticmethod
    def worthwhile() -> bool:
        """A second process pays where there is a second core to run it on."""
        return (os.cpu_count() or 1) > 1

    @classmethod
    def started(cls, module: str) -> "SecondProcess | None":
        """``python -m module`` started where a second core would run it, else None (also when
        the interpreter cannot be started: the caller then does the job itself)."""
        if not cls.worthwhile():
            return None
        try:
            return cls(subprocess.Popen([sys.executable, "-m", module], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        except OSError:
            return None

    def submit(self, job: dict) -> None:
        try:
            self._process.stdin.write(json.dumps(job) + "\n")
            self._process.stdin.flush()  # communicate() closes it
        except OSError:
            pass  # it ended already: result() says why

    def result(self) -> dict:
        """The answer of the job; a :class:`SecondProcessError` when there is none."""
        out, err = self._process.communicate()
        try:  # its last line; anything a library printed before is not ours to read
            reply = json.loads(out.strip().splitlines()[-1]) if out.strip() else None
        except ValueError:
            reply = None
        if isinstance(reply, dict) and "error" in reply:
            raise SecondProcessError(str(reply["error"]), reported=True)
        if self._process.returncode or not isinstance(reply, dict):
            raise SecondProcessError((err.strip().splitlines() or [f"exit status {self._process.returncode}"])[-1],
                                     reported=False)
        return reply

    def cancel(self) -> None:
        if self._process.poll() is None:
            self._process.kill()
            self._process.communicate()


def serve(prepare: Callable[[], None], work: Callable[[dict], dict],
          expected: tuple[type[BaseException], ...] = ()) -> None:
    """The second process's side (its module's ``__main__``): import, read the job, answer."""
    prepare()
    line = sys.stdin.readline()
    if not line:
        return  # the command ended without a job
    try:
        print(json.dumps(work(json.loads(line))))
    except expected as exc:  # the caller says it, as a problem of its own
        print(json.dumps({"error": str(exc)}))
        sys.exit(1)
