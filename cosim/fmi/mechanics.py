"""A plant's mechanics in the per-unit model's terms, and its mappings converted to per unit.

The estimators and the controller work in per unit (Eq. 1-3): time constants T1, T2, Tc in
seconds, speeds and torques in multiples of the rated ones. A vendor's plant FMU may be in
SI units, parametrised by inertias and a stiffness. With the drive's base (``plant.base``:
rated speed w_N in rad/s, rated torque M_N in N·m):

- a speed or torque variable is converted from its declared unit (or the mapping's ``unit``
  when the FMU declares none): per unit = value * factor_to_SI / (w_N or M_N);
- ``plant.mechanics`` names the FMU parameters of the motor side, the load side and the
  shaft; an inertia J becomes ``T = J w_N / M_N``, the stiffness c ``Tc = M_N / (c w_N)``
  (:func:`cosim.fmi.units.time_constant`), a time constant stays as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .units import (BUS_QUANTITY, MAPPING_UNITS, MECHANICS_UNITS, NONE, TIME, describe, per_unit_factor,
                    read_unit, time_constant)
from .variables import VariableTable

WHICH = ("T1", "T2", "Tc")


class MechanicsError(ValueError):
    """A mechanics parameter or a unit that cannot be read; ``key`` is where in the plant spec."""

    def __init__(self, key: tuple, message: str):
        self.key = key
        super().__init__(message)


@dataclass
class Mechanics:
    """Which FMU parameters are T1, T2, Tc, and how their values become seconds."""

    names: dict[str, str] = field(default_factory=dict)  # "T2" -> "J2"
    units: dict[str, tuple] = field(default_factory=dict)  # "T2" -> the parameter's dimension
    base: object = None  # DriveBase or None
    values: dict[str, float] = field(default_factory=dict)  # the per-unit time constants at the start (s)

    def per_unit(self, which: str, value: float) -> float:
        return time_constant(value, self.units[which], which, self.base)

    def which(self, parameter: str) -> str | None:
        return next((w for w, n in self.names.items() if n == parameter), None)


def plant_mechanics(table: VariableTable, spec) -> Mechanics:
    """The plant's :class:`Mechanics` from ``spec.mechanics`` (or, left out, its parameters
    named T1, T2, Tc), their values the scenario's parameters or the FMU's start values.

    Each parameter's unit is the FMU's declared one or the entry's ``unit:``. Where neither
    says it — given ``plant.mechanics`` or ``plant.base``, a vendor's FMU — that is an error
    at the entry: an inertia read as seconds is a controller designed for the wrong drive.
    Parameters found by their names T1, T2, Tc on a plant without a base are the per-unit
    model's own time constants, in s.
    """
    vendor = bool(spec.mechanics) or spec.base is not None
    entries = {w: (p.source, p.unit) for w, p in spec.mechanics.items()} or {
        w: (w, None) for w in WHICH if w in table.variables and table.variables[w].causality == "parameter"}
    mechanics = Mechanics(base=spec.base)
    for which, (name, given_unit) in entries.items():
        key = ("mechanics", which) if spec.mechanics else ("parameters",)
        variable = table.variables.get(name)
        if variable is None:
            raise MechanicsError(key, table.describe(name))
        dims = _mechanics_dimension(which, name, variable, given_unit, table, key, vendor)
        value = spec.parameters.get(name, variable.start)
        mechanics.names[which], mechanics.units[which] = name, dims
        if dims not in (NONE, TIME) and spec.base is None:
            raise MechanicsError(("base",), f"{which} is {name!r} of {table.file_name}, {describe(dims)}: give "
                                 "plant.base (the rated speed in rad/s and torque in N·m) to convert it")
        try:
            mechanics.values[which] = math.nan if value is None else mechanics.per_unit(which, float(value))
        except ValueError as exc:
            raise MechanicsError(key, f"{name!r} of {table.file_name}: {exc}") from None
    return mechanics


def _mechanics_dimension(which: str, name: str, variable, given: str | None, table: VariableTable, key: tuple,
                         vendor: bool) -> tuple:
    """The dimension of a mechanics parameter: its declared unit, else its entry's ``unit``."""
    declared = variable.unit
    forms = MECHANICS_UNITS[which]
    if given is not None:
        if declared is not None and declared != given:
            raise MechanicsError(key, f"{name!r} of {table.file_name} is declared in {declared}, not {given}: leave "
                                 "the entry's unit out")
        read = read_unit(given, table.description)
        if read is None:
            raise MechanicsError(key + ("unit",), f"unit {given!r}: expected {forms}")
        return read[0]
    if declared is None:
        if vendor:
            raise MechanicsError(key, f"{name!r} of {table.file_name} declares no unit, so it is not known whether "
                                 f"it is an inertia, a stiffness or a time: write {{source: {name}, unit: ...}} "
                                 f"with unit {forms}")
        return TIME  # the per-unit model's own parameter, named T1, T2 or Tc
    read = read_unit(declared, table.description)
    if read is None:
        raise MechanicsError(key, f"{name!r} of {table.file_name} is declared in {declared!r}, a unit not known "
                             f"here: write {{source: {name}, unit: ...}} with unit {forms}")
    return read[0]


def to_per_unit(mapping, bus_name: str, variable, table: VariableTable, base, into_fmu: bool):
    """``mapping`` with the scale that takes the variable's unit to the bus's per unit (or the
    mapping unchanged where there is nothing to convert); a MechanicsError for a unit of the
    wrong quantity, a physical unit with neither a scale nor a base, or both."""
    quantity = BUS_QUANTITY.get(bus_name)
    unit = variable.unit
    if mapping.unit is not None:
        if unit is not None and unit != mapping.unit:
            raise MechanicsError((), f"{variable.name!r} of {table.file_name} is declared in {unit}, not "
                                 f"{mapping.unit}: leave the mapping's unit out")
        unit = mapping.unit
    read = read_unit(unit, table.description)
    if mapping.unit is not None and read is None:
        raise MechanicsError((), f"unit {mapping.unit!r}: expected {MAPPING_UNITS}")
    if quantity is not None and base is not None and read is None:
        # with a base every speed and torque is converted from its unit: one nobody states
        # would be taken as per unit, off by the rated speed or torque
        what = "declares no unit" if variable.unit is None else f"is declared in {variable.unit!r}, a unit not known here"
        raise MechanicsError((), f"{bus_name} <- {variable.name!r} of {table.file_name}, which {what}: write "
                             f"{{source: {variable.name}, unit: ...}} with unit {MAPPING_UNITS}")
    if quantity is None or read is None or read[0] == NONE:
        return mapping
    dims, factor = read
    if dims != quantity:
        raise MechanicsError((), f"unit mismatch: {bus_name} is {describe(quantity)}; {variable.name!r} of "
                             f"{table.file_name} is in {unit}, {describe(dims)}")
    explicit = mapping.scale != 1.0 or mapping.offset != 0.0
    if base is None:
        if not explicit:
            raise MechanicsError((), f"{bus_name} is per unit; {variable.name!r} of {table.file_name} is in {unit}: "
                                 "give plant.base (rated speed and torque) or the mapping's scale")
        return mapping
    if explicit:
        raise MechanicsError((), f"{bus_name} <- {variable.name!r}: give either its scale or plant.base, not both "
                             "(plant.base derives the scale from the unit)")
    scale = per_unit_factor(quantity, factor, base)
    return mapping.model_copy(update={"scale": 1.0 / scale if into_fmu else scale})
