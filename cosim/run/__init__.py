"""A run: the plan, the stepping loop, signals, recorder, output writer, metrics and plots.

``run_scenario(path)`` loads a scenario, builds its estimators and its plan, steps it
and writes the results folder (:mod:`cosim.run.outputs`).
"""

from __future__ import annotations

import time as clock
from pathlib import Path

from ..scenario import Document, Scenario, load_scenario
from .estimators import build_estimators, close_estimators
from .loop import Simulation, Stop
from .outputs import OutputWriter, Recorded, RunResult
from .recorder import Recorder, remove


def run_scenario(path: str | Path, overrides=(), out: str | Path | None = None, progress: bool | None = None,
                 figures: bool | None = None) -> RunResult:
    scenario, document = load_scenario(path, list(overrides))
    return run_loaded(scenario, document, out=out, progress=progress, figures=figures)


def results_folder(scenario: Scenario, document: Document, out=None) -> Path:
    """``--out`` as given, else the scenario's ``outputs.folder`` (relative to its file), else results/<name>."""
    if out is not None:
        return Path(out)
    if scenario.outputs.folder:
        return Path(document.file).resolve().parent / scenario.outputs.folder
    return Path("results") / scenario.name


def run_loaded(scenario: Scenario, document: Document, out=None, progress=None, figures=None) -> RunResult:
    estimators = build_estimators(scenario, document)
    folder = results_folder(scenario, document, out)
    try:
        simulation = Simulation(scenario, document, estimators, progress=progress)
    except BaseException:
        close_estimators(estimators)
        raise
    folder.mkdir(parents=True, exist_ok=True)
    raw = folder / ".timeseries.raw"
    recorder = Recorder(raw, simulation.layout.columns, scenario.outputs.chunk)
    started = clock.perf_counter()
    stop: Stop | None = None
    try:
        stop = simulation.execute(recorder)
    except KeyboardInterrupt:
        stop = Stop(recorder.rows, recorder.rows * scenario.step, "interrupted by the user")
    finally:
        simulation.close()
        close_estimators(estimators)
    recorded = Recorded(simulation.layout.columns, recorder.close(), stop, clock.perf_counter() - started,
                        simulation.plant_info)
    draw = scenario.outputs.figures if figures is None else figures
    try:
        return OutputWriter(folder, scenario, document, estimators, draw).write(recorded)
    finally:
        remove(raw)


__all__ = ["RunResult", "Simulation", "Stop", "results_folder", "run_loaded", "run_scenario"]
