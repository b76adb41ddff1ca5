"""The physical quantity of a declared unit, for checking what a mapping puts on the bus.

The bus is per unit: speeds (``w1``, ``w2``, the speed reference) in multiples of the rated
speed, torques (``ms``, ``me``, ``mL``, the load torque) in multiples of the rated torque. A
variable declared in a unit of another quantity (a torque in N·m mapped onto a speed, a
length onto a torque) is a mapping error whatever its scale; one declared in the right
quantity's SI unit needs a scale (the per-unit base).

A unit's quantity is read from its ``<BaseUnit>`` exponents in the model description, or,
for an FMU that names a unit without defining it, from the common spellings below.
"""

from __future__ import annotations

BASE = ("kg", "m", "s", "A", "K", "mol", "cd")  # rad is dimensionless here
SPEED = (0, 0, -1, 0, 0, 0, 0)  # rad/s, 1/s, rpm
TORQUE = (1, 2, -2, 0, 0, 0, 0)  # N·m
NONE = (0,) * 7
QUANTITIES = {SPEED: "a speed", TORQUE: "a torque", NONE: "per unit (dimensionless)"}
SPELLED = {"rad/s": SPEED, "1/s": SPEED, "rpm": SPEED, "r/min": SPEED, "N.m": TORQUE, "N*m": TORQUE, "Nm": TORQUE,
           "N·m": TORQUE, "1": NONE, "": NONE, "pu": NONE, "p.u.": NONE}
# what each bus name of the drive is
BUS_QUANTITY = {"w1": SPEED, "w2": SPEED, "speed_reference": SPEED, "ms": TORQUE, "me": TORQUE, "mL": TORQUE,
                "load_torque": TORQUE}


def dimensions(unit: str | None, description) -> tuple[int, ...] | None:
    """The base-unit exponents of ``unit`` (None: no unit declared, or one we cannot read)."""
    if unit is None:
        return None
    for definition in getattr(description, "unitDefinitions", None) or []:
        if definition.name == unit and definition.baseUnit is not None:
            return tuple(int(getattr(definition.baseUnit, b) or 0) for b in BASE)
    return SPELLED.get(unit.strip())


def describe(dims: tuple[int, ...]) -> str:
    if dims in QUANTITIES:
        return QUANTITIES[dims]
    parts = [f"{b}^{e}" if e != 1 else b for b, e in zip(BASE, dims) if e]
    return "of dimension " + " ".join(parts)
