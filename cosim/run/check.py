"""`cosim check SCENARIO`: every name of a scenario resolved against its FMUs, without a run.

The scenario file is validated as `cosim run` would (a schema error is reported as there);
then, from the model descriptions alone (nothing is instantiated, no binary is loaded), every
problem is listed at once, one line each with its file:line and what exists instead:

- an FMU file that is missing, lacks the interface asked for (``interface``), or has no
  binary for this platform;
- a parameter, start value, input, output or event variable the FMU does not have (with the
  nearest names), or of the wrong causality (a parameter that is not a parameter, an input
  that is not an input, an output that is an input, an event on a fixed parameter);
- an input whose source is not on the bus (the bus's names listed);
- a unit mismatch: a variable declared in a unit of another quantity than its bus name
  (a torque onto a speed), or in an SI unit mapped with no scale onto the per-unit bus;
- a connection from something that is not an estimate, or to something not settable.
"""

from __future__ import annotations

from pathlib import Path

from estimators import ESTIMATE_FIELDS

from ..fmi.runtime import PlantError, chosen_interface, interface_problem, read_description
from ..fmi.mechanics import MechanicsError, plant_mechanics, to_per_unit
from ..fmi.variables import VariableTable, causality_words, parameter_problem
from ..scenario import ScenarioError, load_scenario


def binary_problem(path: Path, description, identifier: str) -> str | None:
    """Why the FMU cannot run on this platform (no binary there), or None."""
    import zipfile

    import fmpy

    folder = fmpy.platform_tuple if description.fmiVersion.startswith("3") else fmpy.platform
    member = f"binaries/{folder}/{identifier}{fmpy.sharedLibraryExtension}"
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    if member in names:
        return None
    sources = any(n.startswith("sources/") for n in names)
    return (f"{path.name} has no binary for this platform ({member})"
            + ("; it has C sources: `fmpy compile` it first" if sources else ""))


class _Checker:
    def __init__(self, scenario, document):
        self.scenario, self.document = scenario, document
        self.base = Path(document.file).resolve().parent
        self.base_of_drive = getattr(scenario.plant, "base", None)  # plant.base (an FMU plant's)
        self.problems: list[str] = []

    def problem(self, path: tuple, message: str) -> None:
        self.problems.append(str(self.document.error(path, message)))

    def units(self):
        plant = self.scenario.plant
        yield ("plant",), plant.instance_name, plant
        for i, component in enumerate(self.scenario.components):
            yield ("components", i), component.name, component

    def run(self) -> list[str]:
        if self.scenario.plant.kind == "recording":
            return self.problems  # a recording's columns are checked when it is loaded
        estimates = {f"{e.name}.{f}" for e in self.scenario.estimators for f in ESTIMATE_FIELDS}
        tables = {}
        bus = set(self.scenario.signals) | estimates
        for key, name, spec in self.units():
            bus |= set(spec.outputs)
            table = self.fmu(key, spec)
            if table is not None:
                tables[name] = (key, spec, table)
        for name, (key, spec, table) in tables.items():
            self.variables(key, spec, table, bus)
        plant = tables.get(self.scenario.plant.instance_name)
        if plant is not None:
            try:
                plant_mechanics(plant[2], self.scenario.plant)
            except MechanicsError as exc:
                self.problem(("plant",) + exc.key, str(exc))
        self.connections(tables, estimates)
        return self.problems

    def fmu(self, key: tuple, spec) -> VariableTable | None:
        path = self.base / spec.fmu
        if not path.exists():
            self.problem(key + ("fmu",), f"expected an existing FMU file, {path.resolve()} not found")
            return None
        try:
            description = read_description(path)
        except PlantError as exc:
            self.problem(key + ("fmu",), str(exc))
            return None
        interfaces = {"co-simulation": description.coSimulation, "model-exchange": description.modelExchange}
        problem = interface_problem(description, spec.interface, path.name)
        if problem:
            self.problem(key + ("interface",), problem)
        else:
            why = binary_problem(path, description, interfaces[chosen_interface(description, spec.interface)]
                                 .modelIdentifier)
            if why:
                self.problem(key + ("fmu",), why)
        return VariableTable(description, spec.parameters, path.name)

    def variables(self, key: tuple, spec, table: VariableTable, bus: set) -> None:
        name = table.file_name
        for group in ("parameters", "start"):
            for variable in getattr(spec, group):
                found = table.variables.get(variable)
                if found is None:
                    self.problem(key + (group, variable), table.describe(variable))
                elif group == "parameters" and parameter_problem(variable, found, name):
                    self.problem(key + (group, variable), parameter_problem(variable, found, name))
        for variable, mapping in spec.inputs.items():
            found = table.variables.get(variable)
            if found is None:
                self.problem(key + ("inputs", variable), table.describe(variable))
            elif found.causality != "input":
                self.problem(key + ("inputs", variable),
                             f"wrong causality: {variable!r} of {name} is {causality_words(found)}, not an input")
            if mapping.source not in bus:
                self.problem(key + ("inputs", variable), f"expected a signal, an FMU output or an estimate, got "
                             f"{mapping.source!r}; the bus has {', '.join(sorted(bus))}")
            elif found is not None:
                self.unit(key + ("inputs", variable), mapping.source, found, mapping, table)
        for bus_name, mapping in spec.outputs.items():
            found = table.variables.get(mapping.source)
            if found is None:
                self.problem(key + ("outputs", bus_name), table.describe(mapping.source))
            elif found.causality == "input":
                self.problem(key + ("outputs", bus_name),
                             f"wrong causality: {mapping.source!r} of {name} is an input, not an output")
            else:
                self.unit(key + ("outputs", bus_name), bus_name, found, mapping, table)
        for j, event in enumerate(spec.events):
            for variable in event.set:
                found = table.variables.get(variable)
                if found is None:
                    self.problem(key + ("events", j, "set", variable), table.describe(variable))
                elif found.causality == "structuralParameter" or not (
                        found.variability == "tunable" or found.causality == "input"):
                    self.problem(key + ("events", j, "set", variable),
                                 f"expected a tunable parameter or input of {name}; {variable!r} is "
                                 f"{causality_words(found)} ({found.variability})")

    def unit(self, path: tuple, bus_name: str, variable, mapping, table) -> None:
        """The conversion `cosim run` makes (:func:`cosim.fmi.mechanics.to_per_unit`), its
        refusal a problem."""
        try:
            to_per_unit(mapping, bus_name, variable, table, self.base_of_drive, into_fmu=False)
        except MechanicsError as exc:
            self.problem(path, str(exc))

    def connections(self, tables: dict, estimates: set) -> None:
        for j, connection in enumerate(self.scenario.connections):
            if connection.source not in estimates:
                self.problem(("connections", j, "from"), f"expected an estimate, got {connection.source!r}; the "
                             f"estimates are {', '.join(sorted(estimates)) or '(none)'}")
            unit, _, variable = connection.target.partition(".")
            entry = tables.get(unit)
            found = entry[2].variables.get(variable) if entry else None
            if found is None or found.causality == "structuralParameter" or not (
                    found.variability == "tunable" or found.causality == "input"):
                self.problem(("connections", j, "to"), f"expected '<FMU>.<tunable parameter or input>', got "
                             f"{connection.target!r}" + (f"; {entry[2].describe(variable)}" if entry and found is None
                                                          else ""))


class BindingError(ScenarioError):
    """A scenario whose FMU bindings `cosim check` refuses: `cosim run` refuses it too. Its
    text is the first problem (each already with its file:line and key), and how many more."""

    def __init__(self, problems: list[str], source: str):
        text = problems[0] + (f" (and {len(problems) - 1} more: `cosim check {source}` lists them)"
                              if len(problems) > 1 else "")
        Exception.__init__(self, text)
        self.file, self.key, self.line, self.message = str(source), None, None, text
        self.problems = problems


def refuse_bad_bindings(scenario, document) -> None:
    """Raise BindingError with the problems `cosim check` finds in the model descriptions."""
    problems = _Checker(scenario, document).run()
    if problems:
        raise BindingError(problems, document.file)


def check_scenario(path, overrides=()) -> list[str]:
    """Every problem of the scenario's FMU bindings, one line each (empty: all resolve).

    First every name against the model descriptions, all problems at once; when those
    resolve, the plan the run builds (:func:`cosim.run.plan.build_plan`): the FMUs
    instantiated and initialised, their binaries loaded, GUIDs and value references used,
    every bus name resolved, the estimators built — so a refusal the run would meet before
    its first step is met here, at the same key, instead.
    """
    from .estimators import build_estimators, close_estimators
    from .plan import build_plan

    scenario, document = load_scenario(path, list(overrides))
    problems = _Checker(scenario, document).run()
    if problems:
        return problems
    estimators = []
    try:
        estimators = build_estimators(scenario, document)
        build_plan(scenario, document, estimators).close()
    except ScenarioError as exc:
        return [str(exc)]
    finally:
        close_estimators(estimators)
    return []
