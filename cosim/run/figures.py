"""The figures of a run (:mod:`cosim.run.plots`), drawn here or in a second process.

Drawing is a third of a short run's time and importing matplotlib another third; neither
needs the loop. :class:`FigureProcess` starts ``python -m cosim.run.figures`` when the run
starts: it imports matplotlib while the FMUs step, then draws from the recording on disk
while this process writes the CSV and MAT files, and says which files it wrote. A machine
with one core draws in the run's own process (:func:`draw`), to the same files.

A job is plain data (:class:`FigureJob`): the recording's path, rows and columns, and what
to draw from it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

MAX_PLOT_POINTS = 20_000  # rows read for the figures: every n-th of a long run


@dataclass
class FigureJob:
    """Figure 3 for each estimator (its members) and Figure 4 for all their T2 estimates."""

    folder: str  # figures/ goes in here
    raw: str  # the recording (float64, row-major) and its shape
    rows: int
    columns: list[str]
    scenario: str
    T2N: float
    formats: list[str]
    estimators: list[tuple[str, list[str]]]  # name, member labels
    labels: list[str]  # every estimate drawn in Figure 4 (fused and members)
    changes: dict[str, list[float]] = field(default_factory=dict)  # estimator -> times of detected changes (s)


def draw(job: FigureJob) -> list[Path]:
    """Draw the job's figures; returns the files written. A :class:`FigureError` says why not."""
    try:
        return _draw(job)
    except (ImportError, OSError, ValueError, RuntimeError) as exc:  # matplotlib missing, a full disk, bad data
        raise FigureError(f"the figures could not be drawn: {type(exc).__name__}: {exc}") from None


def _draw(job: FigureJob) -> list[Path]:
    from .plots import figure3, figure4
    from .recorder import RawTable

    data = RawTable(Path(job.raw), job.rows, job.columns)
    sample = data.strided(max(1, len(data) // MAX_PLOT_POINTS))
    plotted = {name: sample[:, i] for i, name in enumerate(job.columns)}
    folder = Path(job.folder) / "figures"
    paths = []
    for i, (name, members) in enumerate(job.estimators):
        suffix = "" if i == 0 else f"_{name}"
        paths += figure3(folder / f"figure3{suffix}", plotted, name, members, job.T2N, job.formats,
                         changes=job.changes.get(name, ()))
    runs = [(label, plotted["time"], plotted[f"{label}.T2"]) for label in job.labels if f"{label}.T2" in plotted]
    paths += figure4(folder / "figure4", runs, (plotted["time"], plotted["T2"]), job.T2N,
                     title=f"{job.scenario}: identification of T2", formats=job.formats,
                     fused=job.estimators[0][0] if job.estimators else None,
                     changes=job.changes.get(job.estimators[0][0], ()) if job.estimators else ())
    return paths


class FigureError(RuntimeError):
    """The figures could not be drawn; the message says why."""


class FigureProcess:
    """A second interpreter that imports matplotlib at once and draws one job when given it.

    :meth:`started` early, ``submit(job)`` when the recording is complete, ``result()`` for
    the files; ``cancel()`` ends it unused (a run that failed).
    """

    def __init__(self, process: subprocess.Popen):
        self._process = process

    @staticmethod
    def worthwhile() -> bool:
        """A second process pays where there is a second core to run it on."""
        return (os.cpu_count() or 1) > 1

    @classmethod
    def started(cls) -> "FigureProcess | None":
        """A started process where a second core would run it, else None (the run draws in
        its own process, as it does when the interpreter cannot be started)."""
        if not cls.worthwhile():
            return None
        try:
            return cls(subprocess.Popen([sys.executable, "-m", "cosim.run.figures"], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        except OSError:
            return None

    def submit(self, job: FigureJob) -> None:
        try:
            self._process.stdin.write(json.dumps(asdict(job)) + "\n")
            self._process.stdin.flush()  # communicate() closes it
        except OSError:
            pass  # it ended already: result() says why

    def result(self) -> list[Path]:
        out, err = self._process.communicate()
        try:  # its last line; anything a library printed before is not ours to read
            reply = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
        except ValueError:
            reply = {}
        if self._process.returncode or "paths" not in reply:
            why = reply.get("error") or (err.strip().splitlines() or [f"exit status {self._process.returncode}"])[-1]
            raise FigureError(f"the figures could not be drawn: {why}")
        return [Path(p) for p in reply["paths"]]

    def cancel(self) -> None:
        if self._process.poll() is None:
            self._process.kill()
            self._process.communicate()


def _serve() -> None:
    """The second process: import what drawing needs, then draw the job read from stdin."""
    import matplotlib.figure  # noqa: F401 (the point: imported while the run steps)
    from matplotlib.backends import backend_agg  # noqa: F401

    from . import plots  # noqa: F401

    line = sys.stdin.readline()
    if not line:
        return  # the run ended without figures
    job = FigureJob(**json.loads(line))
    job.estimators = [tuple(e) for e in job.estimators]
    try:
        print(json.dumps({"paths": [str(p) for p in draw(job)]}))
    except FigureError as exc:  # said by the run, as a problem of its own
        print(json.dumps({"error": str(exc).removeprefix("the figures could not be drawn: ")}))
        sys.exit(1)


if __name__ == "__main__":
    _serve()
