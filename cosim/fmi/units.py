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
TORQUE = (1, 2, -2, 0, 0, 0, 0)  # N·m; a torsional stiffness in N·m/rad has the same dimension
INERTIA = (1, 2, 0, 0, 0, 0, 0)  # kg·m²
TIME = (0, 0, 1, 0, 0, 0, 0)  # s
NONE = (0,) * 7
QUANTITIES = {SPEED: "a speed", TORQUE: "a torque", INERTIA: "an inertia", TIME: "a time",
              NONE: "per unit (dimensionless)"}
# (dimension, factor to SI) of the common spellings, for FMUs that name a unit without defining it
SPELLED = {"rad/s": (SPEED, 1.0), "1/s": (SPEED, 1.0), "rpm": (SPEED, 2 * 3.141592653589793 / 60),
           "r/min": (SPEED, 2 * 3.141592653589793 / 60), "N.m": (TORQUE, 1.0), "N*m": (TORQUE, 1.0), "Nm": (TORQUE, 1.0),
           "N·m": (TORQUE, 1.0), "N.m/rad": (TORQUE, 1.0), "Nm/rad": (TORQUE, 1.0), "N*m/rad": (TORQUE, 1.0),
           "N m/rad": (TORQUE, 1.0), "N·m/rad": (TORQUE, 1.0), "kg.m2": (INERTIA, 1.0), "kg.m^2": (INERTIA, 1.0),
           "kg*m^2": (INERTIA, 1.0), "kg*m2": (INERTIA, 1.0), "kg m2": (INERTIA, 1.0), "kg m^2": (INERTIA, 1.0),
           "kg·m²": (INERTIA, 1.0), "kgm2": (INERTIA, 1.0), "s": (TIME, 1.0),
           "1": (NONE, 1.0), "": (NONE, 1.0), "pu": (NONE, 1.0), "p.u.": (NONE, 1.0)}
# what a `unit:` may say, by what it gives a unit to (docs: the table of unit forms)
MAPPING_UNITS = "rad/s, 1/s, rpm (speeds), N.m (torques) or 1 (per unit)"
MECHANICS_UNITS = {"T1": "kg.m2 (an inertia) or s (a time constant)", "T2": "kg.m2 (an inertia) or s (a time constant)",
                   "Tc": "N.m/rad (a torsional stiffness) or s (a time constant)"}
# what each bus name of the drive is
BUS_QUANTITY = {"w1": SPEED, "w2": SPEED, "speed_reference": SPEED, "ms": TORQUE, "me": TORQUE, "mL": TORQUE,
                "load_torque": TORQUE}


def read_unit(unit: str | None, description) -> tuple[tuple[int, ...], float] | None:
    """``(base-unit exponents, factor to SI)`` of ``unit`` (None: none declared, or one we cannot read)."""
    if unit is None:
        return None
    for definition in getattr(description, "unitDefinitions", None) or []:
        if definition.name == unit and definition.baseUnit is not None:
            base = definition.baseUnit
            return tuple(int(getattr(base, b) or 0) for b in BASE), float(base.factor or 1.0)
    return SPELLED.get(unit.strip())


def per_unit_factor(quantity: tuple[int, ...], unit_factor: float, base) -> float:
    """What a value of a variable in SI-convertible units is multiplied by to be per unit:
    ``factor_to_SI / (rated speed or rated torque)``."""
    rated = base.speed if quantity == SPEED else base.torque
    return unit_factor / rated


def time_constant(value: float, quantity: tuple[int, ...], which: str, base) -> float:
    """A plant's mechanical parameter as the per-unit model's time constant (s).

    An inertia J (kg·m²) is ``T = J * w_N / M_N`` (T1, T2: the time to accelerate it to rated
    speed under rated torque); a torsional stiffness c (N·m/rad) is ``Tc = M_N / (c * w_N)``;
    a time is itself.
    """
    if quantity == TIME or quantity == NONE:
        return value
    if quantity == INERTIA and which in ("T1", "T2"):
        return value * base.speed / base.torque
    if quantity == TORQUE and which == "Tc":
        return base.torque / (value * base.speed)
    raise ValueError(f"{which} from a parameter {describe(quantity)}: expected an inertia (T1, T2), a stiffness (Tc) or a time")


def describe(dims: tuple[int, ...]) -> str:
    if dims in QUANTITIES:
        return QUANTITIES[dims]
    parts = [f"{b}^{e}" if e != 1 else b for b, e in zip(BASE, dims) if e]
    return "of dimension " + " ".join(parts)
