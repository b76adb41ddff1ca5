"""The fixed-step co-simulation master.

A run is a small system on a signal bus (named values, one per signal):

1. signal sources write the references at t_k;
2. each FMU (in the scenario's order) applies its parameter events and the connections
   aimed at it, takes its inputs from the bus and writes its outputs back; an FMU
   listed later therefore sees the outputs of an earlier one in the same step, an
   earlier one sees a later one's outputs of the previous step;
3. measurement noise (seeded) is added to the copies of the signals the estimators see,
   never to the recorded truth;
4. every estimator steps with its input ``u`` and measurement ``y`` of t_k and writes its
   estimates to the bus;
5. the row of t_k is recorded; every FMU steps from t_k to t_k+1.

So an FMU output reaches an estimator in the same step, and an estimate reaches an FMU
(``connections``) one step later: it acts on the interval [t_k+1, t_k+2].

A recording can stand in for the FMU: its rows are written to the bus instead.
"""

from __future__ import annotations

import math
import sys
import time as clock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimators import NEKF, FilterDivergedError

from .plant import FmuRuntime, PlantError, Recording
from .scenario import FmuPlant, RecordingPlant, Scenario
from .signals import Constant, Csv, Ramp, Reversal, Steps, Table
from .yaml_source import Document, ScenarioError

TRUTH = ("w1", "w2", "ms", "mL", "T2", "me")
ESTIMATE_FIELDS = ("w1", "w2", "ms", "mL", "T2")
MEMBER_FIELDS = ("w1", "w2", "ms", "mL", "T2", "weight", "score")


@dataclass
class Stop:
    """Why a run ended before its last sample."""

    sample: int
    time: float
    message: str


@dataclass
class Layout:
    """The recorded columns and where each group starts."""

    columns: list[str] = field(default_factory=list)

    def add(self, names) -> int:
        start = len(self.columns)
        self.columns.extend(names)
        return start


def build_signal(spec, base: Path):
    kind = spec.type
    if kind == "constant":
        return Constant(spec.value)
    if kind == "steps":
        return Steps(tuple(t for t, _ in spec.steps), tuple(v for _, v in spec.steps), spec.initial)
    if kind == "table":
        return Table(tuple(t for t, _ in spec.points), tuple(v for _, v in spec.points))
    if kind == "ramp":
        return Ramp(spec.slope, spec.start, spec.stop, spec.offset)
    if kind == "reversal":
        return Reversal(spec.amplitude, spec.period, spec.start, spec.ramp_time, spec.cycles)
    return Csv.read(base / spec.file, spec.time_column, spec.value_column, spec.interpolation)


class Run:
    """One scenario, ready to step: the plant opened, the estimators built."""

    def __init__(self, scenario: Scenario, document: Document, estimators: list, progress: bool | None = None):
        self.scenario = scenario
        self.document = document
        self.base = Path(document.file).resolve().parent
        self.estimators = estimators
        self.progress = sys.stderr.isatty() if progress is None else progress
        self.Ts = scenario.step
        self.N = scenario.samples
        self.signals = {}
        for name, spec in scenario.signals.items():
            try:
                self.signals[name] = build_signal(spec, self.base)
            except FileNotFoundError as exc:
                raise document.error(("signals", name, "file"), f"expected an existing CSV file, {exc.filename} not found") from None
            except KeyError as exc:
                raise document.error(("signals", name), f"expected a CSV with a column {exc.args[0]!r}") from None
            except ValueError as exc:
                raise document.error(("signals", name, "file"), str(exc)) from None
        self.fmu: FmuRuntime | None = None
        self.recording: Recording | None = None
        self.plant_info: dict = {}
        self._prepare_plant()
        self._prepare_bus()

    # -- set-up ----------------------------------------------------------------

    def _prepare_plant(self) -> None:
        plant = self.scenario.plant
        if isinstance(plant, RecordingPlant):
            path = self.base / plant.recording
            if not path.exists():
                raise self.document.error(("plant", "recording"), f"expected an existing CSV or MAT file, {path} not found")
            try:
                self.recording = Recording.read(path, plant.columns)
            except KeyError as exc:
                raise self.document.error(("plant", "columns"), f"expected a column {exc.args[0]!r} in {path.name}") from None
            except ValueError as exc:
                raise self.document.error(("plant", "recording"), str(exc)) from None
            times = self.recording.columns["time"]
            if len(times) < self.N:
                raise self.document.error(("duration",), f"expected at most {(len(times) - 1) * self.Ts:g} s, the length of the recording")
            steps = np.diff(times[: self.N])
            if len(steps) and np.abs(steps - self.Ts).max() > 1e-6 * self.Ts + 1e-12:
                raise self.document.error(("step",), f"expected the recording's sample time, {np.median(steps):g} s")
            self.plant_info = {"recording": str(path)}
            return
        path = self.base / plant.fmu
        if not path.exists():
            raise self.document.error(("plant", "fmu"), f"expected an existing FMU file, {path} not found")
        try:
            self.fmu = FmuRuntime(path, plant.instance_name)
        except PlantError as exc:
            raise self.document.error(("plant", "fmu"), str(exc)) from None
        try:
            for key, names in (("inputs", list(plant.inputs)), ("parameters", list(plant.parameters)),
                               ("start", list(plant.start))):
                for name in names:
                    if name not in self.fmu.variables:
                        raise self.document.error(("plant", key, name), f"expected a real variable of {path.name}")
            for name, mapping in plant.outputs.items():
                if mapping.source not in self.fmu.variables:
                    raise self.document.error(("plant", "outputs", name), f"expected a real variable of {path.name}, got {mapping.source!r}")
            for j, event in enumerate(plant.events):
                for name in event.set:
                    variable = self.fmu.variables.get(name)
                    if variable is None or variable.variability not in ("tunable",) and variable.causality != "input":
                        raise self.document.error(("plant", "events", j, "set", name),
                                                  f"expected a tunable parameter or input of {path.name}")
            for j, connection in enumerate(self.scenario.connections):
                target = connection.target.split(".", 1)
                variable = self.fmu.variables.get(target[1]) if len(target) == 2 and target[0] == plant.instance_name else None
                if variable is None or variable.variability != "tunable" and variable.causality != "input":
                    raise self.document.error(("connections", j, "to"),
                                              f"expected '{plant.instance_name}.<tunable parameter or input>', got {connection.target!r}")
            for signal_name, mapping in plant.inputs.items():
                if mapping.source not in self.signals and not self._is_estimate(mapping.source):
                    raise self.document.error(("plant", "inputs", signal_name), f"expected a signal name, got {mapping.source!r}")
            self.fmu.initialise(plant.parameters, plant.start)
        except ScenarioError:
            self.fmu.close()
            raise
        except PlantError as exc:
            self.fmu.close()
            raise self.document.error(("plant",), str(exc)) from None
        self.plant_info = {
            "fmu": str(path),
            "guid": self.fmu.guid,
            "fmi_version": self.fmu.fmi_version,
            "generation_tool": self.fmu.description.generationTool,
        }

    def _is_estimate(self, name: str) -> bool:
        return any(name.startswith(e.name + ".") for e in self.estimators)

    def _prepare_bus(self) -> None:
        scenario = self.scenario
        layout = Layout()
        layout.add(["time"])
        self.signal_names = list(self.signals)
        self.col_signals = layout.add(self.signal_names)
        self.col_truth = layout.add(list(TRUTH))
        noisy = [name for name, std in scenario.noise.std.items() if std > 0]
        for name in scenario.noise.std:
            if name not in ("w1", "w2", "ms", "me", "mL") and name not in self.signals:
                raise self.document.error(("noise", "std", name), "expected a recorded signal: w1, w2, ms, me, mL or a signal name")
        self.noisy = noisy
        self.noise_std = np.array([scenario.noise.std[n] for n in noisy])
        self.col_measured = layout.add([f"{n}_measured" for n in noisy])
        self.estimator_columns = []
        known = set(TRUTH) | set(self.signals)
        for i, (spec, estimator) in enumerate(zip(scenario.estimators, self.estimators)):
            for key in ("u", "y"):
                source = getattr(spec.inputs, key)
                if source not in known:
                    raise self.document.error(("estimators", i, "inputs", key), f"expected one of {sorted(known)}, got {source!r}")
            start = layout.add([f"{estimator.name}.{f}" for f in ESTIMATE_FIELDS])
            members = []
            if not isinstance(estimator, NEKF):
                for member in estimator.member_names:
                    members.append(layout.add([f"{member}.{f}" for f in MEMBER_FIELDS]))
            self.estimator_columns.append((start, members))
        self.layout = layout
        for j, connection in enumerate(scenario.connections):
            name, _, field_ = connection.source.partition(".")
            if name not in [e.name for e in self.estimators] or field_ not in ESTIMATE_FIELDS:
                raise self.document.error(("connections", j, "from"),
                                          f"expected '<estimator>.<{'|'.join(ESTIMATE_FIELDS)}>', got {connection.source!r}")

    # -- the loop ----------------------------------------------------------------

    def _initial_T2(self) -> float:
        plant = self.scenario.plant
        if isinstance(plant, RecordingPlant):
            return plant.T2 if plant.T2 is not None else math.nan
        name = self.scenario.truth.T2
        if not name:
            return math.nan
        if name in plant.parameters:
            return plant.parameters[name]
        variable = self.fmu.variables.get(name)
        return variable.start if variable and variable.start is not None else math.nan

    def execute(self, recorder, chunk: int = 4096) -> Stop | None:
        """Step all samples, appending rows to ``recorder``; returns why it stopped early."""
        scenario, N, Ts = self.scenario, self.N, self.Ts
        plant = scenario.plant
        rng = np.random.default_rng(scenario.noise.seed)
        width = len(self.layout.columns)
        row = np.full(width, np.nan)
        truth = self.col_truth
        T2_true = self._initial_T2()
        truth_mL = scenario.truth.mL

        if self.fmu is not None:
            in_names = list(plant.inputs)
            in_refs = self.fmu.references(in_names, "input")
            in_sources = [plant.inputs[n] for n in in_names]
            out_order = [n for n in ("w1", "w2", "ms", "me") if n in plant.outputs]
            out_refs = self.fmu.references([plant.outputs[n].source for n in out_order], "output")
            out_scale = np.array([plant.outputs[n].scale for n in out_order])
            out_offset = np.array([plant.outputs[n].offset for n in out_order])
            out_cols = [truth + TRUTH.index(n) for n in out_order]
            events = sorted(
                ((int(math.ceil(e.time / Ts - 1e-9)), e.set) for e in plant.events), key=lambda item: item[0]
            )
            connections = [
                (c, self.fmu.references([c.target.split(".", 1)[1]], "connection")[0]) for c in scenario.connections
            ]
        else:
            columns = self.recording.columns
            events, connections = [], []

        estimates: dict[str, float] = {}
        event_index = 0
        started = clock.perf_counter()
        last_report = started
        for c0 in range(0, N, chunk):
            times = (np.arange(c0, min(c0 + chunk, N))) * Ts
            signal_values = {name: source.values(times) for name, source in self.signals.items()}
            noise = rng.standard_normal((len(times), len(self.noisy))) * self.noise_std
            for j, t in enumerate(times):
                k = c0 + j
                row[0] = t
                for i, name in enumerate(self.signal_names):
                    row[self.col_signals + i] = signal_values[name][j]
                bus = {name: signal_values[name][j] for name in self.signal_names}
                try:
                    if self.fmu is not None:
                        while event_index < len(events) and events[event_index][0] <= k:
                            updates = events[event_index][1]
                            values = dict(updates)
                            self.fmu.set(self.fmu.references(values, "event"), list(values.values()), f"event at t = {t:g} s")
                            if scenario.truth.T2 in values:
                                T2_true = values[scenario.truth.T2]
                            event_index += 1
                        if k > 0:
                            for connection, ref in connections:
                                value = connection.scale * estimates[connection.source] + connection.offset
                                self.fmu.set([ref], [value], f"connection {connection.source} -> {connection.target}")
                                if connection.target.split(".", 1)[1] == scenario.truth.T2:
                                    T2_true = value
                        inputs = []
                        for mapping in in_sources:
                            source = bus[mapping.source] if mapping.source in bus else estimates.get(mapping.source, 0.0)
                            inputs.append(mapping.scale * source + mapping.offset)
                        self.fmu.set(in_refs, inputs)
                        outputs = np.asarray(self.fmu.get(out_refs)) * out_scale + out_offset
                        for col, value in zip(out_cols, outputs):
                            row[col] = value
                        row[truth + 3] = bus[truth_mL] if truth_mL in bus else math.nan
                        row[truth + 4] = T2_true
                    else:
                        for i, name in enumerate(TRUTH):
                            source = columns.get(name)
                            row[truth + i] = source[k] if source is not None else (T2_true if name == "T2" else math.nan)
                except PlantError as exc:
                    return Stop(k, t, f"the plant failed at sample {k} (t = {t:.6g} s): {exc}")

                measured = {name: row[truth + TRUTH.index(name)] if name in TRUTH else bus[name] for name in self.noisy}
                for i, name in enumerate(self.noisy):
                    measured[name] = measured[name] + noise[j, i]
                    row[self.col_measured + i] = measured[name]

                for spec, estimator, (start, members) in zip(scenario.estimators, self.estimators, self.estimator_columns):
                    u = self._source(spec.inputs.u, measured, row, bus)
                    y = self._source(spec.inputs.y, measured, row, bus)
                    try:
                        estimate = estimator.step(u, y)
                    except FilterDivergedError as exc:
                        return Stop(k, t, f"estimator {exc}")
                    row[start:start + 4] = estimate.x[:4]
                    row[start + 4] = estimate.T2
                    for f, value in zip(ESTIMATE_FIELDS, row[start:start + 5]):
                        estimates[f"{estimator.name}.{f}"] = value
                    for m, member_start in enumerate(members):
                        row[member_start:member_start + 4] = estimate.members[m, :4]
                        row[member_start + 4] = 1.0 / estimate.members[m, 4]
                        row[member_start + 5] = estimate.weights[m]
                        row[member_start + 6] = estimate.scores[m]
                recorder.append(row)
                if self.fmu is not None and k + 1 < N:
                    try:
                        self.fmu.do_step(t, Ts)
                    except PlantError as exc:
                        return Stop(k + 1, t + Ts, f"the plant failed at sample {k + 1} (t = {t + Ts:.6g} s): {exc}")
            if self.progress:
                now = clock.perf_counter()
                if now - last_report > 0.5 or c0 + chunk >= N:
                    last_report = now
                    done = min(c0 + chunk, N)
                    rate = done / max(now - started, 1e-9)
                    sys.stderr.write(f"\r{scenario.name}: {done}/{N} samples, {100 * done / N:5.1f} %, "
                                     f"{(N - done) / rate:6.1f} s left ")
                    sys.stderr.flush()
        if self.progress:
            sys.stderr.write("\n")
        return None

    def _source(self, name: str, measured: dict, row: np.ndarray, bus: dict) -> float:
        """What an estimator sees of ``name``: the noisy copy if there is one."""
        if name in measured:
            return measured[name]
        if name in bus:
            return bus[name]
        return row[self.col_truth + TRUTH.index(name)]

    def close(self) -> None:
        if self.fmu is not None:
            self.fmu.close()
            self.fmu = None

