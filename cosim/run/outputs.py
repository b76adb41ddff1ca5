"""The results folder of a run, written from its recording.

Layout of ``OUT`` (default ``results/<scenario name>/``), stable for users' scripts:

    timeseries.csv / .mat / .parquet   every recorded column (see ``columns`` in run.json)
    metrics.json, metrics.csv          Eq. (15)-(16) for every estimator and member
    scenario.resolved.yaml             the scenario as run (defaults filled, paths absolute)
    run.json                           complete or not, where and why it stopped, versions,
                                       the FMU's GUID, wall time
    figures/figure3*.png, figures/figure4.png (and .pdf with outputs.figure_formats: [png, pdf])
    report.html                        the summary, warnings, metrics and figures in one page

A run that stops early (an FMU error, a diverged estimator, Ctrl-C) writes everything it
recorded up to that sample and says so in run.json and in its summary.
"""

from __future__ import annotations

import json
import platform
import shutil
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np
import yaml

from ..scenario import Document, Scenario
from . import metrics as metrics_module
from .loop import Stop
from .figures import MAX_PLOT_POINTS, FigureError, FigureJob, FigureProcess, draw
from .recorder import RawTable, write_formats
from .report import write_report
from .trust import Identification, identify

IN_MEMORY_VALUES = 5_000_000  # RunResult.columns is filled up to this many recorded values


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
    identified: list[str] = field(default_factory=list)  # "NAME: T2 = ... s ± ... % (2σ, an upper bound)"
    kept: Path | None = None  # a complete earlier result this incomplete run did not replace

    def table(self) -> str:
        if not self.absolute:
            return "(no estimators)"
        return metrics_module.table(self.absolute, self.relative)

    def warn(self, stream=None) -> None:
        """Each problem of the run as a ``warning:`` line on ``stream`` (stderr)."""
        import sys

        for problem in self.problems:
            print(f"warning: {problem}", file=stream or sys.stderr)

    def summary(self) -> str:
        state = "complete" if self.complete else f"INCOMPLETE, stopped at sample {self.stop.sample}: {self.stop.message}"
        simulated = max(self.samples - 1, 0) * self.scenario.step
        return "\n".join([*self.identified, f"{self.scenario.name}: {self.samples} samples ({simulated:.3f} s simulated) "
                                              f"in {self.wall_time:.2f} s, {state}; results in {self.folder}"
                                              + (f" (the complete earlier results in {self.kept} are kept)"
                                                 if self.kept else "")])


@dataclass
class Recorded:
    """What a finished (or stopped) loop hands to the writer."""

    columns: list[str]
    data: RawTable
    stop: Stop | None
    wall_time: float
    plant_info: dict


def versions() -> dict:
    out = {"python": platform.python_version()}
    for package in ("mnekf-cosim", "fmpy", "numpy", "scipy", "pydantic"):
        try:
            out[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            out[package] = None
    return out


def resolved_scenario(scenario: Scenario, document: Document) -> dict:
    """The scenario as run: defaults filled, every path (FMUs, recordings, CSV signals,
    estimator FMUs, the results folder) absolute, so the file runs from anywhere."""
    data = scenario.model_dump(mode="json", by_alias=True)
    base = Path(document.file).resolve().parent

    def absolute(mapping: dict, key: str) -> None:
        if mapping.get(key):
            mapping[key] = str((base / mapping[key]).resolve())

    for key in ("fmu", "recording"):
        absolute(data["plant"], key)
    for component in data.get("components", []):
        absolute(component, "fmu")
    for estimator in data.get("estimators", []):
        if estimator.get("type") == "FMU":
            absolute(estimator, "fmu")
    for signal in data["signals"].values():
        if signal.get("type") == "csv":
            absolute(signal, "file")
    absolute(data["outputs"], "folder")
    return data


def reference_label(estimators) -> str | None:
    """What the relative errors of Eq. (16) are relative to: the first MNEKF, else the first estimator."""
    for estimator in estimators:
        if getattr(estimator, "kind", "") == "MNEKF":
            return estimator.name
    return estimators[0].name if estimators else None


def files_read(scenario: Scenario, document: Document) -> list[Path]:
    """Every file a run reads (its scenario, FMUs, recordings, CSV signals): a results
    folder holding one of them is never replaced (:mod:`cosim.run.folder`)."""
    data = resolved_scenario(scenario, document)
    paths = [Path(document.file).resolve()]
    paths += [Path(data["plant"][key]) for key in ("fmu", "recording") if data["plant"].get(key)]
    paths += [Path(c["fmu"]) for c in data.get("components", []) if c.get("fmu")]
    paths += [Path(e["fmu"]) for e in data.get("estimators", []) if e.get("type") == "FMU" and e.get("fmu")]
    paths += [Path(s["file"]) for s in data["signals"].values() if s.get("type") == "csv"]
    return paths


def write_failed_status(folder: Path, scenario: Scenario, recorded: Recorded, reason: str, rows: int) -> None:
    """A run whose outputs could not all be written: the partial outputs go (a truncated CSV
    or a 0-byte metrics.json looks like a result), the raw recording stays, and a run.json
    says incomplete and why, written whole or not at all."""
    for path in folder.iterdir():
        if path.name != ".timeseries.raw":
            shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)
    status = {
        "scenario": scenario.name,
        "complete": False,
        "stopped": {"sample": rows, "time": rows * scenario.step, "message": reason},
        "samples_recorded": rows,
        "samples_planned": scenario.samples,
        "recording": ".timeseries.raw (float64, row-major, the columns below)",
        "columns": recorded.columns,
        "versions": versions(),
    }
    temporary = folder / ".run.json.part"
    try:
        temporary.write_text(json.dumps(status, indent=2) + "\n")
        temporary.replace(folder / "run.json")
    except OSError:
        temporary.unlink(missing_ok=True)  # a full disk: no run.json claims anything


PLANT_MISMATCH = 0.05  # a filter's T1 or Tc this far from the plant's is said


def mechanics_warnings(estimators, plant_info: dict) -> list[str]:
    """A filter whose T1 or Tc differs from the plant's (``plant.mechanics``) by more than 5 %:
    its model is not the plant's, and its T2 takes up the difference."""
    plant = plant_info.get("mechanics") or {}
    found = []
    for estimator in estimators:
        config = getattr(estimator, "config", None)
        for name in ("T1", "Tc"):
            truth = plant.get(name)
            if config is None or truth is None or not np.isfinite(truth) or name in config.identify:
                continue  # an identified T1 or Tc is compared with the plant's as an estimate
            ours = getattr(config, name)
            if abs(ours / truth - 1) > PLANT_MISMATCH:
                found.append(f"{estimator.name}: the filters' {name} = {ours:.4g} s differs from the plant's "
                             f"{truth:.4g} s by {100 * (ours / truth - 1):+.0f} %: T2 absorbs the difference; "
                             f"set filter.{name} (or {name}: plant)")
    return found


class OutputWriter:
    """Writes the results folder of one run: time series, metrics, resolved scenario, figures, run.json."""

    def __init__(self, folder: Path, scenario: Scenario, document: Document, estimators: list, figures: bool,
                 figure_process: FigureProcess | None = None):
        self.folder = folder
        self.scenario = scenario
        self.document = document
        self.estimators = estimators
        self.figures = figures
        self.figure_process = figure_process  # started by the caller: draws while the files are written
        self.identification = Identification()

    @property
    def labels(self) -> list[str]:
        return [label for estimator in self.estimators for label in estimator.labels]

    def write(self, recorded: Recorded) -> RunResult:
        drawing = self.figures and len(recorded.data) > 0
        process, self.figure_process = self.figure_process, None
        try:
            # the end-of-run checks before the figures (a strided read of the recording): they
            # mark the small changes the checks report as followed
            self.identification = self._trust(recorded)
            job = self._figure_job(recorded) if drawing else None
            if process is not None and job is not None:
                process.submit(job)
            elif process is not None:
                process.cancel()
            return self._write(recorded, job, process)
        finally:
            if process is not None:
                process.cancel()  # a failed write leaves no process behind

    def _write(self, recorded: Recorded, job: FigureJob | None, process: FigureProcess | None) -> RunResult:
        data = recorded.data
        problems = write_formats(self.folder, recorded.columns, data, self.scenario.outputs.formats)
        problems += self.identification.warnings
        problems += mechanics_warnings(self.estimators, recorded.plant_info)
        # The caller gets the columns in memory for runs of moderate size; a long run is read
        # from its files (everything else below works chunk by chunk).
        columns = None
        if len(data) * len(recorded.columns) <= IN_MEMORY_VALUES:
            table = data.load()
            columns = {name: table[:, i] for i, name in enumerate(recorded.columns)}
        absolute = metrics_module.streamed_mean_absolute_errors(data, self.labels, self.scenario.T2N) if len(data) else {}
        reference = reference_label(self.estimators)
        relative = metrics_module.relative_errors(absolute, reference) if absolute else {}
        complete = recorded.stop is None
        metrics = self._metrics(absolute, relative, reference, len(data), complete)
        resolved = yaml.safe_dump(resolved_scenario(self.scenario, self.document), sort_keys=False)
        (self.folder / "scenario.resolved.yaml").write_text(resolved)
        figure_paths = []
        if job is not None:
            try:
                figure_paths = process.result() if process is not None else draw(job)
            except FigureError as exc:  # the time series and metrics stand; the run says what is missing
                problems.append(str(exc))
        status = self._status(recorded, complete, figure_paths, problems)
        write_report(self.folder, status, metrics, self.identification.lines(), resolved, figure_paths)
        (self.folder / "run.json").write_text(json.dumps(status, indent=2) + "\n")  # last: the run's seal
        return RunResult(self.scenario, self.folder, complete, recorded.stop, len(data), absolute, relative, reference,
                         recorded.wall_time, problems, columns, self.identification.lines())

    def _trust(self, recorded: Recorded) -> Identification:
        """The checks of :mod:`cosim.run.trust` on the estimates (every ``every``-th row of a
        long run, and the last row)."""
        data = recorded.data
        labels = [label for label in self.labels if f"{label}.T2" in recorded.columns]
        if len(data) < 2 or not labels:
            return Identification()
        sample = np.vstack([data.strided(max(1, len(data) // MAX_PLOT_POINTS)), data.last_row()[None, :]])
        index = {name: i for i, name in enumerate(recorded.columns)}
        T2 = {label: sample[:, index[f"{label}.T2"]] for label in labels}
        weights = {label: sample[-1, index[f"{label}.weight"]] for label in labels if f"{label}.weight" in index}
        truth = float(sample[-1, index["T2"]]) if "T2" in index else None
        Tc = {e.name: float(sample[-1, index[f"{e.name}.Tc"]]) for e in self.estimators if f"{e.name}.Tc" in index}
        T1 = {e.name: sample[:, index[f"{e.name}.T1"]] for e in self.estimators if f"{e.name}.T1" in index}
        mechanics = recorded.plant_info.get("mechanics") or {}
        result = identify(sample[:, index["time"]], T2, weights, self.estimators, Tc, T1).with_inertia(
            recorded.plant_info.get("base")).with_truth(truth, mechanics.get("Tc"), mechanics.get("T1"))
        stop = recorded.stop
        return result if stop is None else result.stopped(stop.time, stop.message, self.scenario.duration, stop.diverged)

    def _metrics(self, absolute: dict, relative: dict, reference: str | None, samples: int, complete: bool) -> dict:
        metrics = {
            "absolute": absolute,
            "relative": relative,
            "reference": reference,
            "T2_unit": "T2N",
            "samples": samples,
            "complete": complete,
        }
        (self.folder / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        with open(self.folder / "metrics.csv", "w") as handle:
            handle.write("label,kind," + ",".join(metrics_module.VARIABLES) + "\n")
            for kind, table in (("absolute", absolute), ("relative_percent", relative)):
                for label, errors in table.items():
                    handle.write(f"{label},{kind}," + ",".join("" if errors[v] is None else repr(errors[v])
                                                                for v in metrics_module.VARIABLES) + "\n")
        return metrics

    def _figure_job(self, recorded: Recorded) -> FigureJob:
        scenario = self.scenario
        return FigureJob(folder=str(self.folder), raw=str(recorded.data.path), rows=len(recorded.data),
                         columns=recorded.columns, scenario=scenario.name, T2N=scenario.T2N,
                         formats=list(scenario.outputs.figure_formats),
                         estimators=[(e.name, list(e.member_labels)) for e in self.estimators], labels=self.labels,
                         changes={e.name: [c.time for c in e.changes] for e in self.estimators if e.detects_changes},
                         followed={name: [c["time"] for c in found]
                                   for name, found in self.identification.followed.items() if found})

    def _status(self, recorded: Recorded, complete: bool, figure_paths: list[Path], problems: list[str]) -> dict:
        scenario, stop = self.scenario, recorded.stop
        status = {
            "scenario": scenario.name,
            "scenario_file": str(Path(self.document.file).resolve()),
            "complete": complete,
            "stopped": None if complete else {"sample": stop.sample, "time": stop.time, "message": stop.message},
            "samples_recorded": len(recorded.data),
            "samples_planned": scenario.samples,
            "step": scenario.step,
            "wall_time_s": recorded.wall_time,
            "plant": recorded.plant_info,
            "estimators": {e.name: {"kind": e.kind, "backend": e.backend} for e in self.estimators},
            # how the estimators' copies were measured: made so here, or as a recording declares
            "sensors": {name: {**spec.model_dump(), "applied": scenario.plant.kind != "recording"}
                        for name, spec in scenario.sensors.items()},
            "versions": versions(),
            "columns": recorded.columns,
            "figures": [str(p.relative_to(self.folder)) for p in figure_paths],
            "problems": problems,
            # the checks of cosim.run.trust: an identification with warnings is not to be trusted
            "identification": self.identification.as_json(),
        }
        return status
