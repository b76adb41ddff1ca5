"""What the benchmarks measure against, and how they time a command.

Every command-level figure is a ratio to the *floor*, ``python -c "import numpy, fmpy"``
started the same way (a subprocess of this interpreter, the same environment), timed in the
same run: what any Python tool that steps an FMU pays before it does anything. Ratios to a
reference measured minutes apart on the same machine travel between machines and days far
better than the seconds themselves.
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FLOOR = [sys.executable, "-c", "import numpy, fmpy"]


def timed(argv: list[str], cwd: Path = ROOT) -> tuple[float, float]:
    """Wall and CPU seconds (user + system of the command and the processes it waited for)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    completed = subprocess.run([str(a) for a in argv], capture_output=True, text=True, cwd=cwd)
    wall = time.perf_counter() - start
    if completed.returncode:
        raise SystemExit(f"{' '.join(map(str, argv))} failed:\n{completed.stderr[-2000:]}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def median_wall(argv: list[str], repeats: int = 5, cwd: Path = ROOT) -> float:
    """Median wall seconds of ``repeats`` runs after one warm-up run (disk caches, .pyc files)."""
    timed(argv, cwd)
    return statistics.median(timed(argv, cwd)[0] for _ in range(repeats))


def floor_seconds(repeats: int = 5) -> float:
    return median_wall(FLOOR, repeats)


def cosim(*arguments) -> list[str]:
    """The command line ``cosim ARGUMENTS`` as this interpreter runs it."""
    return [sys.executable, "-m", "cosim.cli", *map(str, arguments)]
