"""`cosim sweep STUDY.yaml`: the cases of a study on Dask, streamed to ``OUT/sweep.csv``.

Two ways to run a case:

replay (open loop: no estimate feeds back into the plant)
    The estimators cannot change the plant's trajectory, so every distinct trajectory
    (the scenario without its estimators) is simulated once, with its seeded
    measurement noise, and every estimator configuration is replayed on all the
    trajectories it applies to in one batched array pass (``R`` runs x ``n`` filters).
cosim (closed loop, or when per-run timeseries are asked for)
    every case is a full co-simulation.

Both give the same numbers for an open-loop case (tests/test_sweep.py checks it bit for
bit). Tasks run on a Dask cluster: a ``LocalCluster`` with one single-threaded worker
process per core started by the command, or an existing scheduler (``--scheduler``).
Rows are appended to ``sweep.csv`` as cases finish; a rerun skips the cases already
there; a case that fails is a row with its error. At the end the file is rewritten in
case order.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import sys
import tempfile
import time as clock
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import metrics as metrics_module
from .estimator_factory import build_estimators
from .study import Case, Study, case_scenario, expand, load_study
from .yaml_source import Document, ScenarioError, load_document

FIXED_COLUMNS = ("case", "case_id", "status", "path", "error")


# -- work done in the workers ---------------------------------------------------------


def simulate_trajectory(base_file: str, values: dict) -> dict:
    """The plant trajectory of a case: every recorded column of a run without estimators."""
    from .master import Run
    from .recorder import Recorder

    scenario, document = case_scenario(load_document(Path(base_file)), Case(0, values, ""))
    scenario = scenario.model_copy(update={"estimators": []})
    run = Run(scenario, document, [], progress=False)
    with tempfile.TemporaryDirectory() as folder:
        recorder = Recorder(Path(folder) / "raw", run.layout.columns)
        try:
            stop = run.execute(recorder)
        finally:
            run.close()
        table = recorder.close().load()
        columns = {name: table[:, i] for i, name in enumerate(run.layout.columns)}
    if stop is not None:
        raise RuntimeError(stop.message)
    return columns


def replay_estimator(spec_json: str, step: float, T2N: float, trajectories: list[dict]) -> list[dict]:
    """One estimator configuration replayed on ``R`` trajectories at once; Eq. (15) per run."""
    from estimators import NEKF

    from pydantic import TypeAdapter

    from .estimator_factory import build_estimator
    from .scenario import Estimator

    spec = TypeAdapter(Estimator).validate_python(json.loads(spec_json), context={"T2N": T2N})
    estimator = build_estimator(spec, step)
    u = np.stack([_seen(t, spec.inputs.u) for t in trajectories], axis=1)
    y = np.stack([_seen(t, spec.inputs.y) for t in trajectories], axis=1)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        result = estimator.run(u, y)
    labels = [estimator.name] + ([] if isinstance(estimator, NEKF) else list(estimator.member_names))
    out = []
    for r, trajectory in enumerate(trajectories):
        columns = {v: trajectory[v] for v in metrics_module.VARIABLES}
        for f, i in (("w1", 0), ("w2", 1), ("ms", 2), ("mL", 3)):
            columns[f"{estimator.name}.{f}"] = result.x[:, r, i]
        columns[f"{estimator.name}.T2"] = result.T2[:, r]
        if not isinstance(estimator, NEKF):
            for m, member in enumerate(estimator.member_names):
                for f, i in (("w1", 0), ("w2", 1), ("ms", 2), ("mL", 3)):
                    columns[f"{member}.{f}"] = result.members[:, r, m, i]
                columns[f"{member}.T2"] = 1.0 / result.members[:, r, m, 4]
        out.append(metrics_module.mean_absolute_errors(columns, labels, T2N))
    return out


def _seen(trajectory: dict, name: str) -> np.ndarray:
    """What an estimator sees of a signal: its noisy copy when the scenario adds noise."""
    return trajectory.get(f"{name}_measured", trajectory[name])


def cosimulate_case(base_file: str, values: dict, timeseries: str | None) -> dict:
    """A full co-simulation of one case; returns Eq. (15) for every label."""
    from .run import run_loaded

    scenario, document = case_scenario(load_document(Path(base_file)), Case(0, values, ""))
    with tempfile.TemporaryDirectory() as folder:
        out = Path(timeseries) if timeseries else Path(folder)
        if not timeseries:
            scenario = scenario.model_copy(update={"outputs": scenario.outputs.model_copy(update={"formats": [], "figures": False})})
        result = run_loaded(scenario, document, out=out, progress=False, figures=None if timeseries else False)
    if not result.complete:
        raise RuntimeError(result.stop.message)
    return result.absolute


# -- planning and bookkeeping ----------------------------------------------------------


@dataclass
class Plan:
    cases: list[Case]
    valid: dict[int, object]  # case index -> Scenario
    errors: dict[int, str]
    labels: list[str]
    open_loop: bool


def plan(study: Study, document: Document) -> tuple[Path, Plan]:
    base_file = Path(document.file).resolve().parent / study.base
    base = load_document(base_file)
    cases = expand(study)
    valid, errors, labels = {}, {}, []
    open_loop = True
    for case in cases:
        try:
            scenario, case_doc = case_scenario(base, case)
            build_estimators(scenario, case_doc)
        except ScenarioError as exc:
            errors[case.index] = str(exc)
            continue
        valid[case.index] = scenario
        if scenario.connections:
            open_loop = False
        for spec in scenario.estimators:
            names = [spec.name]
            if spec.type != "NEKF":
                names += [f"{spec.name}.NEKF{i + 1}" for i in range(len(spec.initial_T2))]
            labels += [n for n in names if n not in labels]
    return base_file, Plan(cases, valid, errors, labels, open_loop)


def trajectory_key(scenario) -> str:
    data = scenario.model_dump(mode="json", by_alias=True)
    for key in ("name", "description", "estimators", "outputs"):
        data.pop(key, None)
    return json.dumps(data, sort_keys=True)


def header(study: Study, labels: list[str]) -> list[str]:
    metrics = [f"{label}.{v}" for label in labels for v in metrics_module.VARIABLES]
    return list(FIXED_COLUMNS) + list(dict.fromkeys(list(study.axes) + [k for c in study.cases for k in c])) + metrics


def _row(columns: list[str], case: Case, status: str, path: str, error: str, absolute: dict) -> dict:
    row = {c: "" for c in columns}
    row.update(case=case.index, case_id=case.case_id, status=status, path=path, error=error)
    for key, value in case.values.items():
        row[key] = json.dumps(value) if isinstance(value, (list, dict)) else value
    for label, errors in absolute.items():
        for variable, value in errors.items():
            key = f"{label}.{variable}"
            if key in row and value is not None:
                row[key] = repr(value)
    return row


def _done(csv_path: Path) -> dict[str, dict]:
    if not csv_path.exists():
        return {}
    with open(csv_path, newline="") as handle:
        return {r["case_id"]: r for r in csv.DictReader(handle) if r.get("status") == "ok"}


class _Progress:
    def __init__(self, total: int, name: str, enabled: bool):
        self.total, self.name, self.enabled = total, name, enabled
        self.done = 0
        self.started = clock.perf_counter()

    def advance(self, count: int = 1) -> None:
        self.done += count
        if not self.enabled:
            return
        elapsed = clock.perf_counter() - self.started
        left = elapsed / self.done * (self.total - self.done) if self.done else math.nan
        sys.stderr.write(f"\r{self.name}: {self.done}/{self.total} runs, {left:6.1f} s left ")
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


# -- execution -------------------------------------------------------------------------


@dataclass
class SweepResult:
    folder: Path
    csv: Path
    total: int
    skipped: int
    executed: int
    failed: int
    path: str
    wall_time: float
    detail: str


class _Serial:
    """Runs tasks in this process, in submission order (``--workers 0``)."""

    def submit(self, function, *args, **_):
        return _Done(function, args)

    def close(self):
        pass


class _Done:
    def __init__(self, function, args):
        self.function, self.args = function, args

    def result(self):
        return self.function(*self.args)


def _client(scheduler: str | None, workers: int | None):
    if workers == 0 and scheduler is None:
        return _Serial(), "serial (in this process)"
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, set_as_default=False), f"Dask scheduler {scheduler}"
    count = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR)
    client = Client(cluster, set_as_default=False)
    client._mnekf_cluster = cluster
    return client, f"Dask LocalCluster, {count} worker processes"


def _as_completed(client, futures):
    if isinstance(client, _Serial):
        yield from futures
        return
    from dask.distributed import as_completed

    yield from as_completed(futures, loop=client.loop)


def run_sweep(study_path: str | Path, out: str | Path | None = None, scheduler: str | None = None,
              workers: int | None = None, limit: int | None = None, progress: bool | None = None) -> SweepResult:
    study, document = load_study(study_path)
    base_file, todo = plan(study, document)
    folder = Path(out) if out else Path(study.outputs.folder or Path("results") / study.name)
    folder.mkdir(parents=True, exist_ok=True)
    csv_path = folder / "sweep.csv"
    columns = header(study, todo.labels)
    done = _done(csv_path)
    if csv_path.exists():
        with open(csv_path, newline="") as handle:
            old_header = next(csv.reader(handle), None)
        if old_header != columns:
            done = {}  # another study wrote this file: start afresh
            csv_path.unlink()
    pending = [c for c in todo.cases if c.case_id not in done]
    if limit is not None:
        pending = pending[:limit]
    use_replay = todo.open_loop and not study.outputs.timeseries
    show = sys.stderr.isatty() if progress is None else progress
    bar = _Progress(len(pending), study.name, show)
    started = clock.perf_counter()
    new_file = not csv_path.exists()
    handle = open(csv_path, "a", newline="")
    writer = csv.DictWriter(handle, fieldnames=columns)
    if new_file:
        writer.writeheader()
        handle.flush()
    failed = 0

    def emit(case, status, path, error="", absolute=None):
        nonlocal failed
        failed += status != "ok"
        writer.writerow(_row(columns, case, status, path, error, absolute or {}))
        handle.flush()
        bar.advance()

    client, where = (None, "") if not pending else _client(scheduler, workers)
    detail = ""
    try:
        for case in [c for c in pending if c.index in todo.errors]:
            emit(case, "error", "-", todo.errors[case.index])
        runnable = [c for c in pending if c.index in todo.valid]
        if runnable and use_replay:
            detail = _replay_path(client, base_file, todo, runnable, emit)
        elif runnable:
            detail = _cosim_path(client, base_file, runnable, folder if study.outputs.timeseries else None, emit)
    finally:
        handle.close()
        if client is not None:
            client.close()
            cluster = getattr(client, "_mnekf_cluster", None)
            if cluster is not None:
                cluster.close()
    _rewrite_sorted(csv_path, columns)
    wall = clock.perf_counter() - started
    path = "replay" if use_replay else "cosim"
    result = SweepResult(folder, csv_path, len(todo.cases), len(done), len(pending), failed, path, wall,
                         f"{where}; {detail}" if where else detail)
    (folder / "sweep.json").write_text(json.dumps({
        "study": study.name, "cases": len(todo.cases), "executed": len(pending), "already_done": len(done),
        "failed": failed, "path": path, "how": result.detail, "wall_time_s": wall}, indent=2) + "\n")
    return result


def _replay_path(client, base_file: Path, todo: Plan, cases: list[Case], emit) -> str:
    groups: dict[str, list[Case]] = {}
    for case in cases:
        groups.setdefault(trajectory_key(todo.valid[case.index]), []).append(case)
    futures = {client.submit(simulate_trajectory, str(base_file), members[0].values, pure=False): key
               for key, members in groups.items()}
    trajectories: dict[str, dict] = {}
    broken: set[str] = set()
    for future in _as_completed(client, list(futures)):
        key = futures[future]
        try:
            trajectories[key] = future.result()
        except Exception as exc:  # a plant that fails: its cases are rows with the error
            broken.add(key)
            for case in groups[key]:
                emit(case, "error", "replay", f"plant: {exc}")
    batches: dict[tuple, list[Case]] = {}
    for key, members in groups.items():
        if key in broken:
            continue
        for case in members:
            scenario = todo.valid[case.index]
            for spec in scenario.estimators:
                spec_json = json.dumps(spec.model_dump(mode="json", by_alias=True), sort_keys=True)
                batches.setdefault((spec_json, scenario.step, scenario.T2N, scenario.samples), []).append(case)
    results: dict[int, dict] = {case.index: {} for key, members in groups.items() if key not in broken for case in members}
    outstanding = {case.index: len(todo.valid[case.index].estimators) for case in cases if case.index in results}
    for index, count in list(outstanding.items()):
        if count == 0:
            emit(next(c for c in cases if c.index == index), "ok", "replay", "", {})
    submitted = {}
    for (spec_json, step, T2N, _), members in batches.items():
        for start in range(0, len(members), 64):
            chunk = members[start:start + 64]
            data = [trajectories[trajectory_key(todo.valid[c.index])] for c in chunk]
            future = client.submit(replay_estimator, spec_json, step, T2N, data, pure=False)
            submitted[future] = chunk
    by_index = {c.index: c for c in cases}
    for future in _as_completed(client, list(submitted)):
        chunk = submitted[future]
        try:
            per_run = future.result()
        except Exception as exc:
            per_run = [exc] * len(chunk)
        for case, absolute in zip(chunk, per_run):
            if case.index not in outstanding:
                continue
            if isinstance(absolute, Exception):
                emit(case, "error", "replay", f"estimator: {absolute}")
                outstanding.pop(case.index)
                continue
            results[case.index].update(absolute)
            outstanding[case.index] -= 1
            if outstanding[case.index] == 0:
                outstanding.pop(case.index)
                emit(by_index[case.index], "ok", "replay", "", results.pop(case.index))
    return (f"replay path: {len(groups) - len(broken)} plant trajectories simulated once, "
            f"{sum(len(m) for m in batches.values())} estimator runs replayed in {len(submitted)} batched passes")


def _cosim_path(client, base_file: Path, cases: list[Case], timeseries_folder: Path | None, emit) -> str:
    futures = {}
    for case in cases:
        target = str(timeseries_folder / f"case{case.index:05d}") if timeseries_folder else None
        futures[client.submit(cosimulate_case, str(base_file), case.values, target, pure=False)] = case
    for future in _as_completed(client, list(futures)):
        case = futures[future]
        try:
            emit(case, "ok", "cosim", "", future.result())
        except Exception as exc:
            emit(case, "error", "cosim", str(exc))
    return f"co-simulation path: {len(cases)} full runs"


def _rewrite_sorted(csv_path: Path, columns: list[str]) -> None:
    with open(csv_path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    latest = {}
    for row in rows:  # a case that failed before and succeeded now keeps the new row
        if row["case_id"] not in latest or row["status"] == "ok":
            latest[row["case_id"]] = row
    ordered = sorted(latest.values(), key=lambda r: int(r["case"]))
    temporary = csv_path.with_suffix(".csv.part")
    with open(temporary, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(ordered)
    temporary.replace(csv_path)
