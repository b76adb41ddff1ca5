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

from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..second_process import SecondProcess, SecondProcessError, serve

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
    followed: dict[str, list[float]] = field(default_factory=dict)  # estimator -> times of small changes followed (s)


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
                         changes=job.changes.get(name, ()), followed=job.followed.get(name, ()))
    runs = [(label, plotted["time"], plotted[f"{label}.T2"]) for label in job.labels if f"{label}.T2" in plotted]
    paths += figure4(folder / "figure4", runs, (plotted["time"], plotted["T2"]), job.T2N,
                     title=f"{job.scenario}: identification of T2", formats=job.formats,
                     fused=job.estimators[0][0] if job.estimators else None,
                     changes=job.changes.get(job.estimators[0][0], ()) if job.estimators else (),
                     followed=job.followed.get(job.estimators[0][0], ()) if job.estimators else ())
    return paths


class FigureError(RuntimeError):
    """The figures could not be drawn; the message says why."""


class FigureProcess:
    """The figures drawn in a second interpreter (:class:`~cosim.second_process.SecondProcess`
    running this module), which imports matplotlib at once and draws one job when given it.

    :meth:`started` early, ``submit(job)`` when the recording is complete, ``result()`` for
    the files; ``cancel()`` ends it unused (a run that failed).
    """

    def __init__(self, process: SecondProcess):
        self._process = process

    @classmethod
    def started(cls) -> "FigureProcess | None":
        """A started process where a second core would run it, else None (the run draws in
        its own process, as it does when the interpreter cannot be started)."""
        process = SecondProcess.started("cosim.run.figures")
        return None if process is None else cls(process)

    def submit(self, job: FigureJob) -> None:
        self._process.submit(asdict(job))

    def result(self) -> list[Path]:
        try:
            reply = self._process.result()
        except SecondProcessError as exc:
            raise FigureError(str(exc) if exc.reported else f"the figures could not be drawn: {exc}") from None
        return [Path(p) for p in reply["paths"]]

    def cancel(self) -> None:
        self._process.cancel()


def _prepare() -> None:
    """What drawing needs, imported while the run steps (the point of the second process)."""
    import matplotlib.figure  # noqa: F401
    from matplotlib.backends import backend_agg  # noqa: F401

    from . import plots  # noqa: F401


def _work(job: dict) -> dict:
    job = FigureJob(**job)
    job.estimators = [tuple(e) for e in job.estimators]
    return {"paths": [str(p) for p in draw(job)]}


if __name__ == "__main__":
    serve(_prepare, _work, expected=(FigureError,))
