"""The fixed-step co-simulation master.

A run is a small system on a signal bus (named values, one per signal):

1. signal sources write the references at t_k;
2. each FMU, in the scenario's ``order`` (default: the plant, then the ``components``),
   applies its parameter events and the connections aimed at it, takes its inputs from
   the bus and writes its outputs to it;
3. measurement noise (seeded) is added to the copies of the signals the estimators see,
   never to the recorded truth;
4. every estimator steps with its input ``u`` and measurement ``y`` of t_k and writes its
   estimates to the bus;
5. the row of t_k is recorded; every FMU sets again those inputs whose source is an FMU
   later in the order (their values of t_k are known only now) and steps to t_k+1.

So an FMU output reaches an estimator, and any FMU, in the same step: with the order
[plant, controller] the plant's states at t_k go to the controller, and the controller's
torque of t_k drives the plant over [t_k, t_k+1] (a sampled controller, as on a digital
drive). An FMU output that depends directly on an input of the same step must come
from an FMU earlier in the order. An estimate reaches an FMU (``connections``) one step
later: it acts on [t_k+1, t_k+2].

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
from .scenario import RecordingPlant, Scenario
from .signals import Constant, Csv, Ramp, Reversal, Steps, Table
from .yaml_source import Document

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


@dataclass
class FmuUnit:
    """One FMU of the system with its bindings to the bus, resolved once."""

    name: str
    runtime: FmuRuntime
    key: tuple  # where it sits in the scenario ("plant",) or ("components", i)
    spec: object
    input_refs: list[int] = field(default_factory=list)
    input_sources: list = field(default_factory=list)
    output_names: list[str] = field(default_factory=list)
    output_refs: list[int] = field(default_factory=list)
    output_scale: np.ndarray | None = None
    output_offset: np.ndarray | None = None
    events: list = field(default_factory=list)
    connections: list = field(default_factory=list)
    refresh: list[int] = field(default_factory=list)  # positions of inputs to set again before doStep


class Run:
    """One scenario, ready to step: the FMUs opened, the estimators built."""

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
        self.units: list[FmuUnit] = []
        self.recording: Recording | None = None
        self.plant_info: dict = {}
        try:
            self._prepare_plant()
            self._prepare_bus()
        except BaseException:
            self.close()
            raise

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
        specs = {plant.instance_name: (("plant",), plant)}
        for i, component in enumerate(self.scenario.components):
            specs[component.name] = (("components", i), component)
        order = self.scenario.order or list(specs)
        for name in order:
            key, spec = specs[name]
            self.units.append(self._open(name, key, spec))
        known = set(self.signals) | {f"{e.name}.{f}" for e in self.estimators for f in ESTIMATE_FIELDS}
        for unit in self.units:
            known |= set(unit.output_names)
        position = {}
        for index, unit in enumerate(self.units):
            for name in unit.output_names:
                position.setdefault(name, index)
        for index, unit in enumerate(self.units):
            for j, (input_name, mapping) in enumerate(unit.spec.inputs.items()):
                if mapping.source not in known:
                    raise self.document.error(unit.key + ("inputs", input_name),
                                              f"expected a signal, an FMU output or an estimate, got {mapping.source!r}")
                if position.get(mapping.source, -1) > index:
                    unit.refresh.append(j)
        for j, connection in enumerate(self.scenario.connections):
            target = connection.target.split(".", 1)
            unit = next((u for u in self.units if len(target) == 2 and u.name == target[0]), None)
            variable = unit.runtime.variables.get(target[1]) if unit else None
            if variable is None or variable.variability != "tunable" and variable.causality != "input":
                raise self.document.error(("connections", j, "to"),
                                          f"expected '<FMU>.<tunable parameter or input>', got {connection.target!r}")
            if target[1] in unit.spec.inputs:
                raise self.document.error(("connections", j, "to"), f"{connection.target} is already fed by {unit.key[0]}.inputs")
            unit.connections.append((connection, unit.runtime.references([target[1]], "connection")[0], target[1]))
        for unit in self.units:
            try:
                unit.runtime.initialise(unit.spec.parameters, unit.spec.start)
            except PlantError as exc:
                raise self.document.error(unit.key, str(exc)) from None
        main = self.units[order.index(plant.instance_name)].runtime
        self.plant_info = {
            "fmu": str(main.path),
            "guid": main.guid,
            "fmi_version": main.fmi_version,
            "generation_tool": main.description.generationTool,
            "components": {u.name: {"fmu": str(u.runtime.path), "guid": u.runtime.guid} for u in self.units},
            "order": order,
        }

    def _open(self, name: str, key: tuple, spec) -> FmuUnit:
        path = self.base / spec.fmu
        if not path.exists():
            raise self.document.error(key + ("fmu",), f"expected an existing FMU file, {path.resolve()} not found")
        try:
            runtime = FmuRuntime(path, name)
        except PlantError as exc:
            raise self.document.error(key + ("fmu",), str(exc)) from None
        try:
            return self._bind(FmuUnit(name=name, runtime=runtime, key=key, spec=spec), path)
        except BaseException:
            runtime.close()
            raise

    def _bind(self, unit: FmuUnit, path: Path) -> FmuUnit:
        """Check the spec's names against the FMU and resolve them to value references."""
        runtime, key, spec = unit.runtime, unit.key, unit.spec
        for group in ("inputs", "parameters", "start"):
            for variable in getattr(spec, group):
                if variable not in runtime.variables:
                    raise self.document.error(key + (group, variable), f"expected a real variable of {path.name}")
        for bus_name, mapping in spec.outputs.items():
            if mapping.source not in runtime.variables:
                raise self.document.error(key + ("outputs", bus_name),
                                          f"expected a real variable of {path.name}, got {mapping.source!r}")
        for j, event in enumerate(spec.events):
            for variable in event.set:
                found = runtime.variables.get(variable)
                if found is None or found.variability != "tunable" and found.causality != "input":
                    raise self.document.error(key + ("events", j, "set", variable),
                                              f"expected a tunable parameter or input of {path.name}")
        unit.input_refs = runtime.references(list(spec.inputs), "input")
        unit.input_sources = list(spec.inputs.values())
        unit.output_names = list(spec.outputs)
        unit.output_refs = runtime.references([m.source for m in spec.outputs.values()], "output")
        unit.output_scale = np.array([m.scale for m in spec.outputs.values()])
        unit.output_offset = np.array([m.offset for m in spec.outputs.values()])
        unit.events = sorted(((int(math.ceil(e.time / self.Ts - 1e-9)), e.set) for e in spec.events), key=lambda e: e[0])
        return unit

    def _prepare_bus(self) -> None:
        scenario = self.scenario
        layout = Layout()
        layout.add(["time"])
        self.signal_names = list(self.signals)
        self.col_signals = layout.add(self.signal_names)
        self.col_truth = layout.add(list(TRUTH))
        published = set(self.signals) | set(TRUTH) | {n for u in self.units for n in u.output_names}
        for name in scenario.noise.std:
            if name not in published:
                raise self.document.error(("noise", "std", name), "expected a recorded signal: w1, w2, ms, me, mL or a signal name")
        self.noisy = [name for name, std in scenario.noise.std.items() if std > 0]
        self.noise_std = np.array([scenario.noise.std[n] for n in self.noisy])
        self.col_measured = layout.add([f"{n}_measured" for n in self.noisy])
        self.estimator_columns = []
        for i, (spec, estimator) in enumerate(zip(scenario.estimators, self.estimators)):
            for key in ("u", "y"):
                source = getattr(spec.inputs, key)
                if source not in published:
                    raise self.document.error(("estimators", i, "inputs", key), f"expected one of {sorted(published)}, got {source!r}")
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
        if name is None:
            return math.nan
        if isinstance(name, float):
            return name
        if name in plant.parameters:
            return plant.parameters[name]
        variable = self.units[[u.name for u in self.units].index(plant.instance_name)].runtime.variables.get(name)
        return variable.start if variable and variable.start is not None else math.nan

    def execute(self, recorder, chunk: int = 4096) -> Stop | None:
        """Step all samples, appending rows to ``recorder``; returns why it stopped early.

        numpy's floating-point warnings are silenced: a diverging estimator is reported
        once, by its own check, with the filter and the sample.
        """
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._execute(recorder, chunk)

    def _execute(self, recorder, chunk: int) -> Stop | None:
        scenario, N, Ts = self.scenario, self.N, self.Ts
        rng = np.random.default_rng(scenario.noise.seed)
        row = np.full(len(self.layout.columns), np.nan)
        truth = self.col_truth
        T2_true = self._initial_T2()
        T2_name = scenario.truth.T2
        plant_name = getattr(scenario.plant, "instance_name", None)
        truth_mL = scenario.truth.mL
        columns = self.recording.columns if self.recording is not None else None
        bus: dict[str, float] = {}
        event_index = {unit.name: 0 for unit in self.units}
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
                    value = signal_values[name][j]
                    row[self.col_signals + i] = value
                    bus[name] = value
                try:
                    for unit in self.units:
                        runtime = unit.runtime
                        events = unit.events
                        while event_index[unit.name] < len(events) and events[event_index[unit.name]][0] <= k:
                            updates = dict(events[event_index[unit.name]][1])
                            runtime.set(runtime.references(updates, "event"), list(updates.values()), f"event at t = {t:g} s")
                            if unit.name == plant_name and T2_name in updates:
                                T2_true = updates[T2_name]
                            event_index[unit.name] += 1
                        if k > 0:
                            for connection, ref, variable in unit.connections:
                                value = connection.scale * bus[connection.source] + connection.offset
                                runtime.set([ref], [value], f"connection {connection.source} -> {connection.target}")
                                if unit.name == plant_name and variable == T2_name:
                                    T2_true = value
                        if unit.input_refs:
                            runtime.set(unit.input_refs, [m.scale * bus.get(m.source, 0.0) + m.offset for m in unit.input_sources])
                        if unit.output_refs:
                            values = np.asarray(runtime.get(unit.output_refs)) * unit.output_scale + unit.output_offset
                            for name, value in zip(unit.output_names, values):
                                bus[name] = value
                except PlantError as exc:
                    return Stop(k, t, f"the plant failed at sample {k} (t = {t:.6g} s): {exc}")
                if columns is not None:
                    for i, name in enumerate(TRUTH):
                        source = columns.get(name)
                        row[truth + i] = source[k] if source is not None else (T2_true if name == "T2" else math.nan)
                        bus[name] = row[truth + i]
                else:
                    for i, name in enumerate(TRUTH):
                        row[truth + i] = bus.get(name, math.nan)
                    row[truth + 3] = bus.get(truth_mL, math.nan) if truth_mL else math.nan
                    row[truth + 4] = T2_true
                    bus["mL"], bus["T2"] = row[truth + 3], T2_true

                measured = {}
                for i, name in enumerate(self.noisy):
                    measured[name] = bus[name] + noise[j, i]
                    row[self.col_measured + i] = measured[name]

                for spec, estimator, (start, members) in zip(scenario.estimators, self.estimators, self.estimator_columns):
                    u = measured.get(spec.inputs.u, bus.get(spec.inputs.u))
                    y = measured.get(spec.inputs.y, bus.get(spec.inputs.y))
                    try:
                        estimate = estimator.step(u, y)
                    except FilterDivergedError as exc:
                        return Stop(k, t, f"estimator {exc}")
                    row[start:start + 4] = estimate.x[:4]
                    row[start + 4] = estimate.T2
                    for f, value in zip(ESTIMATE_FIELDS, row[start:start + 5]):
                        bus[f"{estimator.name}.{f}"] = value
                    for m, member_start in enumerate(members):
                        row[member_start:member_start + 4] = estimate.members[m, :4]
                        row[member_start + 4] = 1.0 / estimate.members[m, 4]
                        row[member_start + 5] = estimate.weights[m]
                        row[member_start + 6] = estimate.scores[m]
                recorder.append(row)
                if k + 1 < N:
                    for unit in self.units:
                        try:
                            if unit.refresh:
                                sources = [unit.input_sources[i] for i in unit.refresh]
                                unit.runtime.set([unit.input_refs[i] for i in unit.refresh],
                                                 [m.scale * bus.get(m.source, 0.0) + m.offset for m in sources])
                            unit.runtime.do_step(t, Ts)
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

    def close(self) -> None:
        for unit in self.units:
            unit.runtime.close()
        self.units = []
