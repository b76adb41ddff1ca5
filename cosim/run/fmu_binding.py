"""Each FMU of a scenario bound to the bus once, before the first step: an immutable
:class:`FmuBinding` per FMU (its runtime, its inputs and outputs as bus slots with their
conversions to per unit, its events and connections) and the plant's true T2 resolved in
one place (:class:`TrueT2`). The stage that steps them is :class:`cosim.run.plant.FmuStage`.

The order of the binding, each step checking its names against the FMU and the bus and
refusing at the scenario's key: open the FMUs (parameters checked, structural ones set);
resolve the plant's mechanics and true T2; resolve each FMU's outputs and events; put every
output on the bus; resolve the inputs (and which of them are set again before ``doStep``);
resolve the connections; initialise, and read every output once.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimators import sample_at

from ..fmi import FmuRuntime, PlantError, SolverSettings, open_fmu
from ..fmi.mechanics import Mechanics, MechanicsError, plant_mechanics, to_per_unit
from ..fmi.runtime import InterfaceError
from ..fmi.variables import parameter_problem
from ..scenario import Document, Scenario
from .bus import Bus, as_slice


@dataclass
class Mapped:
    """Scaled values between bus slots and FMU variables: ``target = scale * source + offset``."""

    refs: list[int]
    slots: np.ndarray
    scale: np.ndarray
    offset: np.ndarray
    plain: bool = field(init=False)  # every scale 1 and offset 0: values pass unchanged
    where: slice | np.ndarray = field(init=False)  # the slots as a slice where they are consecutive

    def __post_init__(self):
        self.plain = bool(np.all(self.scale == 1.0) and np.all(self.offset == 0.0))
        self.where = as_slice(self.slots)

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

    def into(self, values: np.ndarray, out: np.ndarray) -> None:
        """:meth:`from_bus` written into ``out`` (a port's buffer), without a new array."""
        if isinstance(self.where, slice):
            out[:] = values[self.where]
        else:
            values.take(self.where, out=out)
        if not self.plain:
            out *= self.scale
            out += self.offset

    def to_bus(self, read, values: np.ndarray) -> None:
        """Write FMU-side values ``read`` into their bus slots."""
        if self.plain:
            values[self.where] = read
        else:
            values[self.where] = np.asarray(read) * self.scale + self.offset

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


@dataclass(frozen=True)
class FmuBinding:
    """One FMU of the system with everything the stage needs to step it, resolved once."""

    name: str
    runtime: FmuRuntime
    key: tuple  # where it sits in the scenario: ("plant",) or ("components", i)
    spec: object
    inputs: Mapped
    outputs: Mapped
    refresh: Mapped  # inputs from FMUs later in the order, set again before doStep
    external: Mapped  # inputs from no FMU (signals, estimates): parallel coupling sets them first at t_0
    events: tuple[Event, ...]
    links: tuple[Link, ...]


@dataclass(frozen=True)
class TrueT2:
    """The plant parameter that is the true T2, and how its value becomes seconds (an inertia
    in kg·m² through the drive's base, see :mod:`cosim.fmi.mechanics`)."""

    parameter: str | None
    to_seconds: Callable[[float], float]  # the parameter's value -> T2 in s


@dataclass(frozen=True)
class PlantBinding:
    """The scenario's FMUs bound in ``order``, the plant's mechanics and its true T2."""

    units: tuple[FmuBinding, ...]
    plant: FmuBinding
    mechanics: Mechanics
    true_T2: TrueT2
    initial_T2: float  # s; NaN where the scenario gives none


@dataclass
class _Opened:
    """An FMU opened for binding (what :class:`FmuBinding` is made from)."""

    name: str
    runtime: FmuRuntime
    key: tuple
    spec: object
    outputs: list = field(default_factory=list)  # the output mappings, converted to per unit
    events: list = field(default_factory=list)


def bind_fmus(scenario: Scenario, document: Document, base: Path, bus: Bus, estimates: set[str]) -> PlantBinding:
    """Open, bind and initialise the scenario's FMUs; every name is checked against the FMU
    and the bus. On any refusal the FMUs opened so far are closed."""
    plant = scenario.plant
    specs = {plant.instance_name: (("plant",), plant)}
    for i, component in enumerate(scenario.components):
        specs[component.name] = (("components", i), component)
    order = scenario.order or list(specs)
    opened: list[_Opened] = []
    try:
        for name in order:
            key, spec = specs[name]
            opened.append(_open(name, key, spec, base, document, scenario.duration))
        plant_fmu = opened[order.index(plant.instance_name)]
        mechanics, true_T2 = _plant_mechanics(scenario, document, plant_fmu)
        for fmu in opened:
            _bind_variables(fmu, document, scenario.step, true_T2 if fmu is plant_fmu else None, plant.base)
        for fmu in opened:
            for bus_name in fmu.spec.outputs:
                bus.add(bus_name)
        units = _bind_inputs(opened, bus, document, scenario.coupling == "parallel", plant.base,
                             _links(scenario, document, opened, plant_fmu, bus, estimates, true_T2))
        for unit in units:
            try:
                unit.runtime.initialise(unit.spec.parameters, unit.spec.start)
            except PlantError as exc:
                raise document.error(unit.key, str(exc)) from None
            _probe_outputs(unit, document)
    except BaseException:
        for fmu in opened:
            fmu.runtime.close()
        raise
    plant_unit = units[order.index(plant.instance_name)]
    return PlantBinding(tuple(units), plant_unit, mechanics, true_T2, _initial_T2(scenario, plant_unit, true_T2))


def _probe_outputs(unit: FmuBinding, document: Document) -> None:
    """Read each mapped output once after initialisation: a value reference the binary does
    not know (a model description that does not belong to it) is said at its key, before
    the first step (and by ``cosim check``, which builds this plan too)."""
    for bus_name, mapping in unit.spec.outputs.items():
        try:
            unit.runtime.get(unit.runtime.references([mapping.source], "output"))
        except PlantError as exc:
            raise document.error(unit.key + ("outputs", bus_name), str(exc)) from None


def _plant_mechanics(scenario: Scenario, document: Document, plant_unit: _Opened) -> tuple[Mechanics, TrueT2]:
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


def _open(name: str, key: tuple, spec, base: Path, document: Document, duration: float) -> _Opened:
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
    return _Opened(name=name, runtime=runtime, key=key, spec=spec)


def _bind_variables(fmu: _Opened, document: Document, Ts: float, true_T2: TrueT2 | None, drive_base) -> None:
    """Check the spec's variable names against the FMU; its outputs converted to per unit
    and its events, each with its sample (:func:`estimators.sample_at`).

    ``true_T2`` is the plant's parameter that is the true T2 (None for other FMUs): an event
    that sets it changes the recorded truth from then on. ``drive_base`` converts outputs in
    physical units to per unit.
    """
    runtime, key, spec = fmu.runtime, fmu.key, fmu.spec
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
    convert = Conversions(document, fmu, drive_base)
    fmu.outputs = [convert.mapping("outputs", bus_name, mapping, bus_name) for bus_name, mapping in spec.outputs.items()]
    name = true_T2.parameter if true_T2 else None
    fmu.events = sorted((Event(sample_at(e.time, Ts), runtime.references(list(e.set), "event"),
                               list(e.set.values()), true_T2.to_seconds(e.set[name]) if name in e.set else None)
                         for e in spec.events), key=lambda e: e.sample)


@dataclass(frozen=True)
class Conversions:
    """How one FMU's mappings become per unit (:func:`cosim.fmi.mechanics.to_per_unit`), with
    a refused one said at its key of the scenario."""

    document: Document
    fmu: _Opened
    drive_base: object  # plant.base, or None

    def mapping(self, group: str, name: str, mapping, bus_name: str):
        """``spec.<group>[name]`` (an output: ``name`` the bus name; an input: the FMU
        variable) with the scale to per unit; outputs are read, inputs written."""
        runtime, into_fmu = self.fmu.runtime, group == "inputs"
        variable = runtime.variables[name if into_fmu else mapping.source]
        try:
            return to_per_unit(mapping, bus_name, variable, runtime.table, self.drive_base, into_fmu)
        except MechanicsError as exc:
            raise self.document.error(self.fmu.key + (group, name), str(exc)) from None


def _settable(runtime: FmuRuntime, name: str) -> bool:
    """Settable during a run: an input, or a tunable parameter (a structural one only in
    configuration mode, before initialisation)."""
    variable = runtime.variables.get(name)
    return variable is not None and variable.causality != "structuralParameter" and (
        variable.variability == "tunable" or variable.causality == "input")


def _bind_inputs(opened: list[_Opened], bus: Bus, document: Document, parallel: bool, drive_base,
                 links: dict[str, list[Link]]) -> list[FmuBinding]:
    """Every input's source on the bus; those from an FMU later in the order are refreshed
    (sequential coupling; in parallel coupling every input is set after every output is
    read). Returns the bindings, complete."""
    position = {}
    for index, fmu in enumerate(opened):
        for name in fmu.spec.outputs:
            position.setdefault(name, index)
    bindings = []
    for index, fmu in enumerate(opened):
        for input_name, mapping in fmu.spec.inputs.items():
            if mapping.source not in bus:
                raise document.error(fmu.key + ("inputs", input_name),
                                     f"expected a signal, an FMU output or an estimate, got {mapping.source!r}; "
                                     f"the bus has {bus.available()}")
        convert = Conversions(document, fmu, drive_base)
        mappings = [convert.mapping("inputs", name, m, m.source) for name, m in fmu.spec.inputs.items()]
        inputs = Mapped.of(fmu.runtime.references(list(fmu.spec.inputs), "input"),
                           [bus.slots[m.source] for m in mappings], mappings)
        outputs = Mapped.of(fmu.runtime.references([m.source for m in fmu.outputs], "output"),
                            [bus.slots[n] for n in fmu.spec.outputs], fmu.outputs)
        bindings.append(FmuBinding(
            name=fmu.name, runtime=fmu.runtime, key=fmu.key, spec=fmu.spec, inputs=inputs, outputs=outputs,
            refresh=inputs.subset([] if parallel else
                                  [j for j, m in enumerate(mappings) if position.get(m.source, -1) > index]),
            external=inputs.subset([j for j, m in enumerate(mappings) if m.source not in position]),
            events=tuple(fmu.events), links=tuple(links.get(fmu.name, ()))))
    return bindings


def _links(scenario, document, opened: list[_Opened], plant_fmu: _Opened, bus, estimates,
           true_T2: TrueT2) -> dict[str, list[Link]]:
    """Each connection as a :class:`Link` of the FMU it writes into (by name); one into the
    plant's true-T2 parameter (the one resolved with its unit, :func:`_plant_mechanics`)
    moves the recorded truth, in s."""
    links: dict[str, list[Link]] = {}
    for j, connection in enumerate(scenario.connections):
        if connection.source not in estimates:
            raise document.error(("connections", j, "from"),
                                 f"expected an estimate '<estimator>.<w1|w2|ms|mL|T2>', got {connection.source!r}; "
                                 f"the estimates are {', '.join(sorted(estimates)) or '(none)'}")
        target = connection.target.split(".", 1)
        fmu = next((u for u in opened if len(target) == 2 and u.name == target[0]), None)
        if fmu is None or not _settable(fmu.runtime, target[1]):
            raise document.error(("connections", j, "to"),
                                 f"expected '<FMU>.<tunable parameter or input>', got {connection.target!r}")
        if target[1] in fmu.spec.inputs:
            raise document.error(("connections", j, "to"), f"{connection.target} is already fed by {fmu.key[0]}.inputs")
        sets_T2 = fmu is plant_fmu and target[1] == true_T2.parameter
        links.setdefault(fmu.name, []).append(Link(
            bus.slots[connection.source], fmu.runtime.references([target[1]], "connection")[0], connection.scale,
            connection.offset, f"{connection.source} -> {connection.target}", true_T2.to_seconds if sets_T2 else None))
    return links


def _initial_T2(scenario: Scenario, plant_unit: FmuBinding, true_T2: TrueT2) -> float:
    if isinstance(scenario.truth.T2, float):
        return scenario.truth.T2
    name = true_T2.parameter
    if name is None:
        return math.nan
    if name in scenario.plant.parameters:
        return true_T2.to_seconds(scenario.plant.parameters[name])
    variable = plant_unit.runtime.variables.get(name)
    return true_T2.to_seconds(variable.start) if variable and variable.start is not None else math.nan
