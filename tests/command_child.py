"""The child of the tests' ``cosim`` helper (scenario_support.cosim): ``python -m cosim.cli``
from its first line on, in a process forked from a server that has the libraries loaded."""

from __future__ import annotations

import io
import locale
import os
import sys
import traceback


def run(argv: list[str], cwd: str, path: list[str], environ: dict[str, str], out: str, err: str,
        status_file: str) -> None:
    """``cosim ARGV`` in ``cwd`` with ``environ``, its streams on the files ``out`` and ``err``; the
    process ends with the command's exit status, also written to ``status_file``: the fork
    server's report of it can be lost when threads start and join children at once (CPython
    gh-130895: two polls of one child race, and the loser records 255). ``path`` is a fresh
    interpreter's ``sys.path`` (the test process's may hold what an FMU put there, e.g.
    pythonfmu's resources)."""
    os.environ.clear()
    os.environ.update(environ)
    os.chdir(cwd)
    sys.path[:] = [cwd, *path]  # as `python -m` starts: the current folder first
    for fd, name in ((1, out), (2, err)):
        os.dup2(os.open(name, os.O_WRONLY | os.O_TRUNC), fd)
    encoding = environ.get("PYTHONIOENCODING") or locale.getpreferredencoding(False)
    sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), encoding=encoding)
    sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), encoding=encoding, errors="backslashreplace",
                                  line_buffering=True)
    sys.argv = [os.path.join(os.path.dirname(sys.executable), "cosim"), *argv]
    status = 1
    try:
        from cosim.cli import main

        status = main(argv)
    except SystemExit as exc:  # argparse's errors and --help end the interpreter so
        if exc.code is None or isinstance(exc.code, int):
            status = exc.code or 0
        else:  # a message: printed to stderr, status 1
            print(exc.code, file=sys.stderr)
            status = 1
    except BaseException:
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except OSError:
                status = status or 120  # as the interpreter ends when flushing at exit fails
        with open(status_file, "w") as record:
            record.write(str(status))
        os._exit(status)
