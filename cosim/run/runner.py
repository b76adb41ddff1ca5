"""``run_scenario(path)``: load a scenario, build its estimators and its plan, step it and
write the results folder (:mod:`cosim.run.outputs`)."""

from __future__ import annotations

import dataclasses
import shutil
import time as clock
from pathlib import Path

from ..scenario import Document, Scenario, load_scenario
from .check import refuse_bad_bindings
from .estimators import build_estimators, close_estimators
from .figures import FigureProcess
from .loop import Simulation, Stop
from .folder import ResultsFolder, ResultsFolderError
from .outputs import OutputWriter, Recorded, RunResult, files_read, write_failed_status
from .recorder import Recorder, remove


def run_scenario(path: str | Path, overrides=(), out: str | Path | None = None, progress: bool | None = None,
                 figures: bool | None = None, force: bool = False,
                 figure_process: FigureProcess | None = None) -> RunResult:
    """Load and run a scenario. ``figure_process``: a :class:`~cosim.run.figures.FigureProcess`
    started by the caller (the command line starts one at once), to draw the figures in
    while the files are written; without one they are drawn in this process."""
    scenario, document = load_scenario(path, list(overrides))
    return run_loaded(scenario, document, out=out, progress=progress, figures=figures, force=force,
                      figure_process=figure_process)


def results_folder(scenario: Scenario, document: Document, out=None) -> Path:
    """``--out`` as given, else the scenario's ``outputs.folder`` (relative to its file), else results/<name>."""
    if out is not None:
        return Path(out)
    if scenario.outputs.folder:
        return Path(document.file).resolve().parent / scenario.outputs.folder
    return Path("results") / scenario.name


def run_loaded(scenario: Scenario, document: Document, out=None, progress=None, figures=None,
               force: bool = False, figure_process: FigureProcess | None = None) -> RunResult:
    """Run a loaded scenario into its results folder (see :mod:`cosim.run.folder`); a scenario
    `cosim check` refuses is refused (:class:`~cosim.run.check.BindingError`) before anything runs."""
    refuse_bad_bindings(scenario, document)
    estimators = build_estimators(scenario, document)
    try:
        with ResultsFolder(results_folder(scenario, document, out), force, files_read(scenario, document)) as folder:
            simulation = Simulation(scenario, document, estimators, progress=progress)
            check_room(scenario, len(simulation.layout.columns), folder.staging.parent)
            return _run(scenario, document, simulation, estimators, folder, figures, figure_process)
    finally:
        close_estimators(estimators)


# The most a value of one column takes on disk while a run is written: the raw recording (8 bytes)
# and beside it, at the end, each time-series file: CSV "%.17g" text (a sign, 17 digits, the point,
# "e-308" and the separator: 25), MAT and Parquet (8, before compression); and per column and file
# its name and headers (a MAT variable's: its tag, dimensions and name, under 256 bytes).
BYTES_PER_VALUE = {"raw": 8, "csv": 25, "mat": 8, "parquet": 8}
BYTES_PER_COLUMN = 256


def check_room(scenario: Scenario, columns: int, where: Path) -> None:
    """Refuse a run whose files could not fit on the disk of ``where``, before its first step."""
    formats = scenario.outputs.formats
    each = BYTES_PER_VALUE["raw"] + sum(BYTES_PER_VALUE[f] for f in formats)
    needed = columns * (scenario.samples * each + BYTES_PER_COLUMN * (1 + len(formats)))
    free = shutil.disk_usage(where).free
    if needed > free:
        raise ResultsFolderError(
            f"the run's files may take up to {needed / 1e9:.1f} GB ({scenario.samples:,} samples x {columns:,} columns "
            f"in {', '.join(formats) or 'the raw recording'}) and {where} has "
            f"{free / 1e9:.1f} GB free: shorten duration, raise step, or record fewer formats (outputs.formats)")


def _run(scenario, document, simulation, estimators, folder: ResultsFolder, figures,
         figure_process: FigureProcess | None = None) -> RunResult:
    """Step, record and write into the staging folder; publish it whatever happened."""
    raw = folder.staging / ".timeseries.raw"
    recorder = Recorder(raw, simulation.layout.columns, scenario.outputs.chunk)
    started = clock.perf_counter()
    stop: Stop | None = None
    try:
        stop = simulation.execute(recorder)
        data = recorder.close()
    except KeyboardInterrupt:
        stop = Stop(recorder.rows, recorder.rows * scenario.step, "interrupted by the user", interrupted=True)
        data = recorder.close()
    except OSError as exc:  # the recording itself cannot be written (a full disk)
        recorder.abandon()
        recorded = Recorded(simulation.layout.columns, None, None, clock.perf_counter() - started, {})
        reason = f"recording failed near sample {recorder.rows} ({exc.strerror or exc})"
        target, kept = _keep_failed(folder, scenario, recorded, reason, recorder.rows)
        raise ResultsFolderError(f"{reason}; {target} holds no results{kept}") from None
    finally:
        simulation.close()
    recorded = Recorded(simulation.layout.columns, data, stop, clock.perf_counter() - started, simulation.plant_info)
    draw = scenario.outputs.figures if figures is None else figures
    try:
        result = OutputWriter(folder.staging, scenario, document, estimators, draw, figure_process).write(recorded)
    except KeyboardInterrupt:
        # the recording stays (its raw file), run.json says what happened, and the interruption
        # goes on up: it stops a sweep as an interruption of its loop does, not only this case
        target, kept = _keep_failed(folder, scenario, recorded, "interrupted while writing", len(data))
        raise KeyboardInterrupt(f"while writing; what was recorded is kept in {target / '.timeseries.raw'}{kept}") \
            from None
    except OSError as exc:
        target, kept = _keep_failed(folder, scenario, recorded, f"writing failed: {exc}", len(data))
        raise ResultsFolderError(f"writing failed: {exc}; what was recorded is kept in "
                                 f"{target / '.timeseries.raw'}{kept}") from None
    remove(raw)  # only once every output exists
    if result.complete:
        return dataclasses.replace(result, folder=folder.publish())
    # a stopped or interrupted run: never in the place of a complete earlier result
    published = folder.publish_incomplete()
    return dataclasses.replace(result, folder=published, kept=folder.target if published != folder.target else None)


def _keep_failed(folder: ResultsFolder, scenario, recorded: Recorded, reason: str, rows: int) -> tuple[Path, str]:
    """A run whose outputs could not be written: its status written, its folder put where it
    hides no complete earlier result; returns that folder and what the message adds."""
    write_failed_status(folder.staging, scenario, recorded, reason, rows)
    target = folder.publish_incomplete()
    kept = "" if target == folder.target else f"; the complete earlier results in {folder.target} are kept"
    return target, kept
