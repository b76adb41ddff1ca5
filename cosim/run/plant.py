"""The plant side of a planned run: the scenario's FMUs on the bus, or a recording.

Both stages have one interface for the loop (:mod:`cosim.run.loop`):

``publish(k, t, values)``
    write the plant's values of sample ``k`` to the bus: for FMUs, in the scenario's
    ``order``, apply the parameter events due, the connections (from ``k = 1`` on: an
    estimate acts one step later), set the inputs from the bus and read the outputs;
``truth(k, values, out)``
    write the true ``w1 w2 ms mL T2 me`` of sample ``k`` into ``out`` (NaN where unknown);
``advance(k, t, Ts, values)``
    set again the inputs whose source is an FMU later in the order, then step every FMU
    from ``t`` to ``t + Ts`` (a recording has nothing to advance).

Every name was resolved when the stage was built: the loop sees slots and value
references only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from operator import le
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimators import sample_at

from ..fmi import FmuRuntime, PlantError, Recording, SolverSettings, open_fmu
from ..fmi.runtime import InterfaceError
from ..fmi.mechanics import Mechanics, MechanicsError, plant_mechanics, to_per_unit
from ..fmi.variables import parameter_problem
from ..scenario import Document, Scenario
from ..scenario.schema import DEFAULT_OUTPUT_LIMIT
from ..scenario.complete import read_recording
from .bus import Bus

TRUTH = ("w1", "w2", "ms", "mL", "T2", "me")
ML, T2 = TRUTH.index("mL"), TRUTH.index("T2")


class PlantFailure(Exception):
    """An FMU failed at a sample; the run stops there and keeps what it recorded."""

    def __init__(self, sample: int, time: float, error: PlantError):
        self.sample, self.time = sample, time
        super().__init__(f"the plant failed at sample {sample} (t = {time:.6g} s): {error}")


@dataclass
class Mapped:
    """Scaled values between bus slots and FMU variables: ``target = scale * source + offset``."""

    refs: list[int]
    slots: np.ndarray
    scale: np.ndarray
    offset: np.ndarray
    plain: bool = field(init=False)  # every scale 1 and offset 0: values pass unchanged

    def __post_init__(self):
        self.plain = bool(np.all(self.scale == 1.0) and np.all(self.offset == 0.0))

    @classmethod
    def of(cls, refs, slots, mappings) -> "Mapped":
        return cls(list(refs), np.array(slots, dtype=int), np.array([m.scale for m in mappings], dtype=float),
                   np.array([m.offset for m in mappings], dtype=float))

    def __bool__(self) -> bool:
        return bool(self.refs)

    def from_bus(self, values: np.ndarray):
        """The FMU-side values of the mapped bus slots."""
        if self.plain:
            return values[self.slots]
        return values[self.slots] * self.scale + self.offset

    def to_bus(self, read, values: np.ndarray) -> None:
        """Write FMU-side values ``read`` into their bus slots."""
        if self.plain:
            values[self.slots] = read
        else:
            values[self.slots] = np.asarray(read) * self.scale + self.offset

    def subset(self, positions: list[int]) -> "Mapped":
        return Mapped([self.refs[i] for i in positions], self.slots[positions], self.scale[positions],
                      self.offset[positions])


@dataclass
class Event:
    sample: int
    refs: list[int]
    values: list[float]
    true_T2: float | None  # the plant's true T2 from this event on, if it sets it


@dataclass
class Link:
    """A connection: an estimate written to an FMU variable one step later."""

    slot: int
    ref: int
    scale: float
    offset: float
    label: str
    true_T2: Callable[[float], float] | None  # the FMU value written -> the true T2 (s), for the plant's T2 parameter


@dataclass
class FmuUnit:
    """One FMU of the system with its bindings to the bus."""

    name: str
    runtime: FmuRuntime
    key: tuple  # where it sits in the scenario: ("plant",) or ("components", i)
    spec: object
    inputs: Mapped | None = None
    outputs: Mapped | None = None
    refresh: Mapped | None = None  # inputs from FMUs later in the order, set again before doStep
    external: Mapped | None = None  # inputs from no FMU (signals, estimates): parallel coupling sets them first at t_0
    events: list[Event] = field(default_factory=list)
    links: list[Link] = field(default_factory=list)
    next_event: int = 0


class FmuStage:
    """The scenario's FMUs, stepped in order; tracks the plant's true T2."""

    measured = None  # FMUs give true values: the measured copies come from the noise alone

    def __init__(self, units: list[FmuUnit], truth_slots: list[int], mL_slot: int, true_T2: float, info: dict,
                 parallel: bool = False, bus: Bus | None = None):
        self.units = units
        self.parallel = parallel
        # the bus slot each TRUTH value is read from; -1 (the bus's NaN slot) where there is none
        sources = list(truth_slots)
        sources[ML] = mL_slot
        self.truth_sources = np.array(sources, dtype=int)
        self.true_T2 = true_T2
        self.info = info
        # every FMU output on the bus, and how large it may grow (limits): a diverged FMU stops
        # the run at the sample it diverged, not as a complete run of astronomic numbers
        watched = [(bus.slots[name], unit.spec.limits.get(name, DEFAULT_OUTPUT_LIMIT), f"{unit.name}.{m.source}", name)
                   for unit in units for name, m in unit.spec.outputs.items()] if bus is not None else []
        self.watch = np.array([w[0] for w in watched], dtype=int)
        self.bounds = [float(w[1]) for w in watched]
        self.watched = [w[2:] for w in watched]

    def _check_outputs(self, k: int, t: float, values: np.ndarray) -> None:
        # Python floats: on a handful of outputs a third of what the numpy expression costs
        current = values[self.watch].tolist()
        if all(map(le, map(abs, current), self.bounds)):  # NaN compares False
            return
        i = next(i for i, (x, bound) in enumerate(zip(current, self.bounds)) if not abs(x) <= bound)
        variable, bus_name = self.watched[i]
        state = "not finite" if not math.isfinite(current[i]) else f"beyond its limit ±{self.bounds[i]:g}"
        raise PlantFailure(k, t, PlantError(f"{variable} (bus {bus_name}) = {current[i]:.6g} is {state}: the FMU "
                                            f"diverged (the limit is limits.{bus_name} of the FMU's spec)"))

    def publish(self, k: int, t: float, values: np.ndarray) -> None:
        """Events, connections and inputs of t_k to every FMU, and their outputs of t_k to the
        bus: unit by unit in the order (sequential), or every output first, read on the
        inputs of the previous step, then every input (parallel)."""
        try:
            if self.parallel:
                for unit in self.units:
                    if k == 0 and unit.external:  # no previous step: the outputs of t_0 see its signals
                        unit.runtime.set(unit.external.refs, unit.external.from_bus(values))
                    if unit.outputs:
                        unit.outputs.to_bus(unit.runtime.get(unit.outputs.refs), values)
            for unit in self.units:
                runtime = unit.runtime
                while unit.next_event < len(unit.events) and unit.events[unit.next_event].sample <= k:
                    event = unit.events[unit.next_event]
                    runtime.set(event.refs, event.values, f"event at t = {t:g} s")
                    if event.true_T2 is not None:
                        self.true_T2 = event.true_T2
                    unit.next_event += 1
                if k > 0:
                    for link in unit.links:
                        value = link.scale * values[link.slot] + link.offset
                        runtime.set([link.ref], [value], f"connection {link.label}")
                        if link.true_T2 is not None:
                            self.true_T2 = link.true_T2(value)
                if unit.inputs:
                    runtime.set(unit.inputs.refs, unit.inputs.from_bus(values))
                if unit.outputs and not self.parallel:
                    unit.outputs.to_bus(runtime.get(unit.outputs.refs), values)
        except PlantError as exc:
            raise PlantFailure(k, t, exc) from None
        self._check_outputs(k, t, values)

    def truth(self, k: int, values: np.ndarray, out: np.ndarray) -> None:
        out[:] = values[self.truth_sources]
        out[T2] = self.true_T2

    def truth_names(self) -> set[str]:
        """The truth's names this stage writes itself (the FMUs' outputs are on the bus)."""
        return {"T2"}

    def advance(self, k: int, t: float, Ts: float, values: np.ndarray) -> None:
        for unit in self.units:
            try:
                if unit.refresh:
                    unit.runtime.set(unit.refresh.refs, unit.refresh.from_bus(values))
                unit.runtime.do_step(t, Ts)
            except PlantError as exc:
                raise PlantFailure(k + 1, t + Ts, exc) from None

    def close(self) -> None:
        for unit in self.units:
            unit.runtime.close()
        self.units = []


class RecordingStage:
    """A recording in place of the FMUs: its rows are the truth and go to the bus.

    A recording with a ``w1_measured`` column writes it, each sample, into ``measured_slot``
    (set by the plan): the measured copy of ``w1`` the estimators see.
    """

    def __init__(self, recording: Recording, true_T2: float, info: dict):
        self.columns = [recording.columns.get(name) for name in TRUTH]
        self.measured = recording.columns.get("w1_measured")
        self.measured_slot = -1
        self.true_T2 = true_T2
        self.info = info

    def publish(self, k: int, t: float, values: np.ndarray) -> None:
        if self.measured is not None:
            values[self.measured_slot] = self.measured[k]

    def truth(self, k: int, values: np.ndarray, out: np.ndarray) -> None:
        for i, column in enumerate(self.columns):
            out[i] = column[k] if column is not None else (self.true_T2 if i == T2 else math.nan)

    def truth_names(self) -> set[str]:
        """The truth's names this recording writes: its columns, and T2."""
        return {name for name, column in zip(TRUTH, self.columns) if column is not None} | {"T2"}

    def advance(self, k: int, t: float, Ts: float, values: np.ndarray) -> None:
        pass

    def close(self) -> None:
        pass


# -- building the stages ---------------------------------------------------------------


def recording_stage(scenario: Scenario, document: Document, base: Path) -> RecordingStage:
    plant = scenario.plant
    path = base / plant.recording
    recording = read_recording(scenario, document)
    times = recording.columns["time"]
    N, Ts = scenario.samples, scenario.step
    if len(times) < 2:
        raise document.error(("plant", "recording"), f"expected at least two samples in {path.name}, it has {len(times)}")
    if len(times) < N:
        raise document.error(("duration",), f"expected at most {(len(times) - 1) * Ts:g} s, the length of the recording")
    steps = np.diff(times[:N])
    if len(steps) and np.abs(steps - Ts).max() > 1e-6 * Ts + 1e-12:
        raise document.error(("step",), f"expected the recording's sample time, {np.median(steps):g} s")
    true_T2 = plant.T2 if plant.T2 is not None else (scenario.truth.T2 if isinstance(scenario.truth.T2, float) else math.nan)
    return RecordingStage(recording, true_T2, {"recording": str(path)})


def fmu_stage(scenario: Scenario, document: Document, base: Path, bus: Bus, estimates: set[str]) -> FmuStage:
    """Open, bind and initialise the FMUs; every name is checked against the FMU and the bus."""
    plant = scenario.plant
    specs = {plant.instance_name: (("plant",), plant)}
    for i, component in enumerate(scenario.components):
        specs[component.name] = (("components", i), component)
    order = scenario.order or list(specs)
    units: list[FmuUnit] = []
    try:
        for name in order:
            key, spec = specs[name]
            units.append(_open(name, key, spec, base, document, scenario.duration))
        plant_unit = units[order.index(plant.instance_name)]
        mechanics, true_T2 = _plant_mechanics(scenario, document, plant_unit)
        for unit in units:
            _bind_variables(unit, document, scenario.step, true_T2 if unit is plant_unit else None, plant.base)
        for unit in units:
            for bus_name in unit.spec.outputs:
                bus.add(bus_name)
        _bind_inputs(units, bus, document, scenario.coupling == "parallel", plant.base)
        _bind_connections(scenario, document, units, plant_unit, bus, estimates, true_T2)
        for unit in units:
            try:
                unit.runtime.initialise(unit.spec.parameters, unit.spec.start)
            except PlantError as exc:
                raise document.error(unit.key, str(exc)) from None
            _probe_outputs(unit, document)
    except BaseException:
        for unit in units:
            unit.runtime.close()
        raise
    info = {**_info(plant_unit, units, order, scenario.coupling), "mechanics": mechanics.values,
            "base": None if plant.base is None else {"speed": plant.base.speed, "torque": plant.base.torque}}
    return FmuStage(units, [bus.slots.get(name, -1) for name in TRUTH], _mL_slot(scenario, document, bus),
                    _initial_T2(scenario, plant_unit, true_T2), info, scenario.coupling == "parallel", bus)


def _probe_outputs(unit: FmuUnit, document: Document) -> None:
    """Read each mapped output once after initialisation: a value reference the binary does
    not know (a model description that does not belong to it) is said at its key, before
    the first step (and by ``cosim check``, which builds this plan too)."""
    for bus_name, mapping in unit.spec.outputs.items():
        try:
            unit.runtime.get(unit.runtime.references([mapping.source], "output"))
        except PlantError as exc:
            raise document.error(unit.key + ("outputs", bus_name), str(exc)) from None


@dataclass(frozen=True)
class TrueT2:
    """The plant parameter that is the true T2, and how its value becomes seconds (an inertia
    in kg·m² through the drive's base, see :mod:`cosim.fmi.mechanics`)."""

    parameter: str | None
    to_seconds: Callable[[float], float]  # the parameter's value -> T2 in s


def _plant_mechanics(scenario: Scenario, document: Document, plant_unit: FmuUnit) -> tuple[Mechanics, TrueT2]:
    try:
        mechanics = plant_mechanics(plant_unit.runtime.table, scenario.plant)
    except MechanicsError as exc:
        raise document.error(("plant",) + exc.key, str(exc)) from None
    name = scenario.truth.T2
    if isinstance(name, str) and "T2" not in scenario.truth.model_fields_set and "T2" in mechanics.names:
        name = mechanics.names["T2"]  # the load side's parameter is the truth unless the file says otherwise
    if isinstance(name, str) and "T2" in scenario.truth.model_fields_set and name not in plant_unit.runtime.variables:
        raise document.error(("truth", "T2"), f"expected a number of seconds or a parameter of the plant: "
                                              f"{plant_unit.runtime.describe(name)}")
    which = mechanics.which(name) if isinstance(name, str) else None
    convert = (lambda value, w=which: mechanics.per_unit(w, value)) if which else float
    return mechanics, TrueT2(name if isinstance(name, str) else None, convert)


def _open(name: str, key: tuple, spec, base: Path, document: Document, duration: float) -> FmuUnit:
    path = base / spec.fmu
    if not path.exists():
        raise document.error(key + ("fmu",), f"expected an existing FMU file, {path.resolve()} not found")
    solver = SolverSettings(spec.solver.method, spec.solver.relative_tolerance, spec.solver.max_step, spec.solver.step,
                            duration)
    try:
        runtime = open_fmu(path, name, spec.interface, solver)
    except PlantError as exc:
        where = "interface" if isinstance(exc, InterfaceError) else "fmu"
        raise document.error(key + (where,), str(exc)) from None
    for variable in spec.parameters:
        found = runtime.variables.get(variable)
        problem = runtime.describe(variable) if found is None else parameter_problem(variable, found, path.name)
        if problem:
            runtime.close()
            raise document.error(key + ("parameters", variable), problem)
    try:
        runtime.configure(spec.parameters)  # structural parameters first: they size the arrays
    except PlantError as exc:
        runtime.close()
        raise document.error(key + ("parameters",), str(exc)) from None
    return FmuUnit(name=name, runtime=runtime, key=key, spec=spec)


def _bind_variables(unit: FmuUnit, document: Document, Ts: float, true_T2: TrueT2 | None, drive_base) -> FmuUnit:
    """Check the spec's variable names against the FMU and resolve them to value references.

    ``true_T2`` is the plant's parameter that is the true T2 (None for other FMUs): an event
    that sets it changes the recorded truth from then on. ``drive_base`` converts outputs in
    physical units to per unit.
    """
    runtime, key, spec = unit.runtime, unit.key, unit.spec
    path = runtime.path
    for group in ("inputs", "parameters", "start"):
        for variable in getattr(spec, group):
            if variable not in runtime.variables:
                raise document.error(key + (group, variable), runtime.describe(variable))
    for bus_name, mapping in spec.outputs.items():
        if mapping.source not in runtime.variables:
            raise document.error(key + ("outputs", bus_name), runtime.describe(mapping.source))
    for j, event in enumerate(spec.events):
        for variable in event.set:
            if not _settable(runtime, variable):
                raise document.error(key + ("events", j, "set", variable),
                                     f"expected a tunable parameter or input of {path.name}")
    outputs = [_per_unit(document, key + ("outputs", bus_name), mapping, bus_name, runtime.variables[mapping.source],
                         runtime, drive_base, into_fmu=False) for bus_name, mapping in spec.outputs.items()]
    unit.outputs = Mapped.of(runtime.references([m.source for m in outputs], "output"), [], outputs)
    name = true_T2.parameter if true_T2 else None
    unit.events = sorted((Event(sample_at(e.time, Ts), runtime.references(list(e.set), "event"),
                                list(e.set.values()), true_T2.to_seconds(e.set[name]) if name in e.set else None)
                          for e in spec.events), key=lambda e: e.sample)
    return unit


def _per_unit(document: Document, key: tuple, mapping, bus_name: str, variable, runtime, drive_base, into_fmu: bool):
    try:
        return to_per_unit(mapping, bus_name, variable, runtime.table, drive_base, into_fmu)
    except MechanicsError as exc:
        raise document.error(key, str(exc)) from None


def _settable(runtime: FmuRuntime, name: str) -> bool:
    """Settable during a run: an input, or a tunable parameter (a structural one only in
    configuration mode, before initialisation)."""
    variable = runtime.variables.get(name)
    return variable is not None and variable.causality != "structuralParameter" and (
        variable.variability == "tunable" or variable.causality == "input")


def _bind_inputs(units: list[FmuUnit], bus: Bus, document: Document, parallel: bool, drive_base) -> None:
    """Every input's source on the bus; those from an FMU later in the order are refreshed
    (sequential coupling; in parallel coupling every input is set after every output is read)."""
    position = {}
    for index, unit in enumerate(units):
        unit.outputs.slots = np.array([bus.slots[n] for n in unit.spec.outputs], dtype=int)
        for name in unit.spec.outputs:
            position.setdefault(name, index)
    for index, unit in enumerate(units):
        mappings = list(unit.spec.inputs.values())
        for input_name, mapping in unit.spec.inputs.items():
            if mapping.source not in bus:
                raise document.error(unit.key + ("inputs", input_name),
                                     f"expected a signal, an FMU output or an estimate, got {mapping.source!r}; "
                                     f"the bus has {bus.available()}")
        mappings = [_per_unit(document, unit.key + ("inputs", name), m, m.source, unit.runtime.variables[name],
                              unit.runtime, drive_base, into_fmu=True) for name, m in unit.spec.inputs.items()]
        unit.inputs = Mapped.of(unit.runtime.references(list(unit.spec.inputs), "input"),
                                [bus.slots[m.source] for m in mappings], mappings)
        unit.refresh = unit.inputs.subset([] if parallel else
                                          [j for j, m in enumerate(mappings) if position.get(m.source, -1) > index])
        unit.external = unit.inputs.subset([j for j, m in enumerate(mappings) if m.source not in position])


def _bind_connections(scenario, document, units, plant_unit, bus, estimates, true_T2: "TrueT2") -> None:
    """Each connection as a :class:`Link`; one into the plant's true-T2 parameter (the one
    resolved with its unit, :func:`_plant_mechanics`) moves the recorded truth, in s."""
    for j, connection in enumerate(scenario.connections):
        if connection.source not in estimates:
            raise document.error(("connections", j, "from"),
                                 f"expected an estimate '<estimator>.<w1|w2|ms|mL|T2>', got {connection.source!r}; "
                                 f"the estimates are {', '.join(sorted(estimates)) or '(none)'}")
        target = connection.target.split(".", 1)
        unit = next((u for u in units if len(target) == 2 and u.name == target[0]), None)
        if unit is None or not _settable(unit.runtime, target[1]):
            raise document.error(("connections", j, "to"),
                                 f"expected '<FMU>.<tunable parameter or input>', got {connection.target!r}")
        if target[1] in unit.spec.inputs:
            raise document.error(("connections", j, "to"), f"{connection.target} is already fed by {unit.key[0]}.inputs")
        sets_T2 = unit is plant_unit and target[1] == true_T2.parameter
        unit.links.append(Link(bus.slots[connection.source], unit.runtime.references([target[1]], "connection")[0],
                               connection.scale, connection.offset, f"{connection.source} -> {connection.target}",
                               true_T2.to_seconds if sets_T2 else None))


def _mL_slot(scenario: Scenario, document: Document, bus: Bus) -> int:
    """Where the true load torque is read; a name given in the file must be on the bus."""
    name = scenario.truth.mL
    if not name:
        return -1
    if name not in bus:
        if "mL" in scenario.truth.model_fields_set:
            raise document.error(("truth", "mL"), f"expected a signal or an FMU output, got {name!r}; "
                                                  f"the bus has {bus.available()}")
        return -1  # the default 'load_torque' is not there: no true load torque
    return bus.slots[name]


def _initial_T2(scenario: Scenario, plant_unit: FmuUnit, true_T2: TrueT2) -> float:
    if isinstance(scenario.truth.T2, float):
        return scenario.truth.T2
    name = true_T2.parameter
    if name is None:
        return math.nan
    if name in scenario.plant.parameters:
        return true_T2.to_seconds(scenario.plant.parameters[name])
    variable = plant_unit.runtime.variables.get(name)
    return true_T2.to_seconds(variable.start) if variable and variable.start is not None else math.nan


def _info(plant_unit: FmuUnit, units: list[FmuUnit], order: list[str], coupling: str) -> dict:
    main = plant_unit.runtime
    return {
        "fmu": str(main.path),
        "guid": main.guid,
        "fmi_version": main.fmi_version,
        "interface": main.interface,
        "generation_tool": main.description.generationTool,
        "components": {u.name: {"fmu": str(u.runtime.path), "guid": u.runtime.guid, "interface": u.runtime.interface}
                       for u in units},
        "order": order,
        "coupling": coupling,
    }
