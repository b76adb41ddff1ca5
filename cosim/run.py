"""Run a scenario and write its results folder.

Layout of ``OUT`` (default ``results/<scenario name>/``), stable for users' scripts:

    timeseries.csv / .mat / .parquet   every recorded column (see ``columns`` in run.json)
    metrics.json, metrics.csv          Eq. (15)-(16) for every estimator and member
    scenario.resolved.yaml             the scenario as run (defaults filled, paths absolute)
    run.json                           complete or not, where and why it stopped, versions,
                                       the FMU's GUID, wall time
    figures/figure3*.png|pdf, figures/figure4.png|pdf

A run that stops early (an FMU error, a diverged estimator, Ctrl-C) writes everything it
recorded up to that sample and says so in run.json and in its summary.
"""

from __future__ import annotations

import json
import platform
import time as clock
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import yaml

from estimators import NEKF

from . import metrics as metrics_module
from .estimator_factory import build_estimators
from .master import Run, Stop
from .plots import figure3, figure4
from .recorder import Recorder, remove, write_formats
from .scenario import Scenario, load_scenario
from .yaml_source import Document

IN_MEMORY_VALUES = 5_000_000  # RunResult.columns is filled up to this many recorded values
MAX_PLOT_POINTS = 20_000


@dataclass
class RunResult:
    scenario: Scenario
    folder: Path
    complete: bool
    stop: Stop | None
    samples: int
    absolute: dict
    relative: dict
    reference: str | None
    wall_time: float
    problems: list[str]
    columns: dict[str, np.ndarray] | None  # None for runs too long to hold in memory

    def table(self) -> str:
        if not self.absolute:
            return "(no estimators)"
        return metrics_module.table(self.absolute, self.relative)

    def summary(self) -> str:
        state = "complete" if self.complete else f"INCOMPLETE, stopped at sample {self.stop.sample}: {self.stop.message}"
        simulated = max(self.samples - 1, 0) * self.scenario.step
        return (f"{self.scenario.name}: {self.samples} samples ({simulated:.3f} s simulated) "
                f"in {self.wall_time:.2f} s, {state}; results in {self.folder}")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for package in ("mnekf-cosim", "fmpy", "numpy", "scipy", "pydantic"):
        try:
            out[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            out[package] = None
    return out


def resolved_scenario(scenario: Scenario, document: Document) -> dict:
    data = scenario.model_dump(mode="json", by_alias=True)
    base = Path(document.file).resolve().parent
    plant = data["plant"]
    for key in ("fmu", "recording"):
        if key in plant:
            plant[key] = str((base / plant[key]).resolve())
    for signal in data["signals"].values():
        if signal.get("type") == "csv":
            signal["file"] = str((base / signal["file"]).resolve())
    return data


def run_scenario(path: str | Path, overrides=(), out: str | Path | None = None, progress: bool | None = None,
                 figures: bool | None = None) -> RunResult:
    scenario, document = load_scenario(path, list(overrides))
    return run_loaded(scenario, document, out=out, progress=progress, figures=figures)


def run_loaded(scenario: Scenario, document: Document, out=None, progress=None, figures=None) -> RunResult:
    estimators = build_estimators(scenario, document)
    folder = Path(out) if out is not None else Path(scenario.outputs.folder or Path("results") / scenario.name)
    if not folder.is_absolute() and out is None and scenario.outputs.folder:
        folder = Path(document.file).resolve().parent / folder
    system = Run(scenario, document, estimators, progress=progress)
    folder.mkdir(parents=True, exist_ok=True)
    raw = folder / ".timeseries.raw"
    recorder = Recorder(raw, system.layout.columns, scenario.outputs.chunk)
    started = clock.perf_counter()
    stop: Stop | None = None
    try:
        stop = system.execute(recorder)
    except KeyboardInterrupt:
        stop = Stop(recorder.rows, recorder.rows * scenario.step, "interrupted by the user")
    finally:
        system.close()
    wall = clock.perf_counter() - started
    data = recorder.close()
    try:
        return _finish(scenario, document, system, estimators, folder, data, stop, wall, figures)
    finally:
        remove(raw)


def _finish(scenario, document, system, estimators, folder, data, stop, wall, figures) -> RunResult:
    columns_list = system.layout.columns
    problems = write_formats(folder, columns_list, data, scenario.outputs.formats)
    # The caller gets the columns in memory for runs of moderate size; a long run is read
    # from its files (everything else below works chunk by chunk).
    columns = None
    if len(data) * len(columns_list) <= IN_MEMORY_VALUES:
        table = data.load()
        columns = {name: table[:, i] for i, name in enumerate(columns_list)}
    labels = []
    members_of = {}
    for estimator in estimators:
        labels.append(estimator.name)
        members_of[estimator.name] = [] if isinstance(estimator, NEKF) else list(estimator.member_names)
        labels.extend(members_of[estimator.name])
    absolute = metrics_module.streamed_mean_absolute_errors(data, labels, scenario.T2N) if len(data) else {}
    reference = _reference(estimators)
    relative = metrics_module.relative_errors(absolute, reference) if absolute else {}
    complete = stop is None
    metrics = {
        "absolute": absolute,
        "relative": relative,
        "reference": reference,
        "T2_unit": "T2N",
        "samples": len(data),
        "complete": complete,
    }
    (folder / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    with open(folder / "metrics.csv", "w") as handle:
        handle.write("label,kind," + ",".join(metrics_module.VARIABLES) + "\n")
        for kind, table in (("absolute", absolute), ("relative_percent", relative)):
            for label, errors in table.items():
                handle.write(f"{label},{kind}," + ",".join("" if errors[v] is None else repr(errors[v]) for v in metrics_module.VARIABLES) + "\n")
    with open(folder / "scenario.resolved.yaml", "w") as handle:
        yaml.safe_dump(resolved_scenario(scenario, document), handle, sort_keys=False)

    draw = scenario.outputs.figures if figures is None else figures
    figure_paths = []
    if draw and len(data):
        figures_folder = folder / "figures"
        every = max(1, len(data) // MAX_PLOT_POINTS)
        sample = data.strided(every)
        plotted = {name: sample[:, i] for i, name in enumerate(columns_list)}
        for estimator in estimators:
            suffix = "" if estimator is estimators[0] else f"_{estimator.name}"
            figure_paths += figure3(figures_folder / f"figure3{suffix}", plotted, estimator.name,
                                    members_of[estimator.name], scenario.T2N)
        runs = [(label, plotted["time"], plotted[f"{label}.T2"]) for label in labels if f"{label}.T2" in plotted]
        figure_paths += figure4(figures_folder / "figure4", runs, (plotted["time"], plotted["T2"]), scenario.T2N,
                                title=f"{scenario.name}: identification of T2")

    status = {
        "scenario": scenario.name,
        "scenario_file": str(Path(document.file).resolve()),
        "complete": complete,
        "stopped": None if complete else {"sample": stop.sample, "time": stop.time, "message": stop.message},
        "samples_recorded": len(data),
        "samples_planned": scenario.samples,
        "step": scenario.step,
        "wall_time_s": wall,
        "plant": system.plant_info,
        "versions": versions(),
        "columns": columns_list,
        "figures": [str(p.relative_to(folder)) for p in figure_paths],
        "problems": problems,
    }
    (folder / "run.json").write_text(json.dumps(status, indent=2) + "\n")
    return RunResult(scenario, folder, complete, stop, len(data), absolute, relative, reference, wall, problems, columns)


def _reference(estimators) -> str | None:
    for estimator in estimators:
        if getattr(estimator, "kind", "") == "MNEKF":
            return estimator.name
    return estimators[0].name if estimators else None


__all__ = ["RunResult", "run_scenario", "run_loaded"]
