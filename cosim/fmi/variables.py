"""The variables of an FMU as the bus sees them: scalars, array elements, their types and units.

Read from the model description alone (no instance): :class:`VariableTable` serves both the
runtime (:mod:`cosim.fmi.runtime`) and the checks that run before anything is instantiated
(``cosim check``).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FmuVariable:
    """One value the bus can exchange with the FMU: a scalar, or one element of an array."""

    name: str  # "w1", or an element "y[2]"
    vr: int
    causality: str
    variability: str
    start: float | None
    type: str = "Float64"  # the FMI type (Real, Float64, Float32, Int8 ... UInt64, Integer, Boolean, Enumeration)
    element: int | None = None  # 0-based row-major position in its array; None for a scalar
    size: int = 1  # the number of elements of its array
    handle: int = -1  # what :meth:`FmuRuntime.references` returns for it: the value reference of a
    # plain scalar (Real / Float64), a number of our own above 2**32 otherwise
    unit: str | None = None  # the declared unit (its own or its declared type's)


PARAMETER_CAUSALITIES = frozenset({"parameter", "structuralParameter"})


def causality_words(variable: FmuVariable) -> str:
    """``an output``, ``a parameter``, ``a local`` ...: a variable's causality in a sentence."""
    causality = variable.causality or "local"
    return {"input": "an input", "output": "an output", "independent": "the independent variable"}.get(
        causality, f"a {causality}")


def parameter_problem(name: str, variable: FmuVariable, file_name: str) -> str | None:
    """Why ``variable`` cannot be given under ``parameters`` (None when it can): the key sets
    parameters, not outputs or inputs (an input's value before the run is ``start``)."""
    if variable.causality in PARAMETER_CAUSALITIES:
        return None
    return f"wrong causality: {name!r} of {file_name} is {causality_words(variable)}, not a parameter"


# getter/setter names by FMI type; the bus value is a float
ACCESSORS = {
    "2": {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"},
    "3": {"Float64": "Float64", "Float32": "Float32", "Int8": "Int8", "UInt8": "UInt8", "Int16": "Int16",
          "UInt16": "UInt16", "Int32": "Int32", "UInt32": "UInt32", "Int64": "Int64", "UInt64": "UInt64",
          "Enumeration": "Int64", "Boolean": "Boolean"},
}
PLAIN = {"Real", "Float64"}
SPECIAL_BASE = 2**32  # above every value reference (uint32)


def to_fmu(kind: str, value: float):
    """A bus value as the FMU's type wants it."""
    if kind == "Boolean":
        return bool(value)
    if kind in ("Float64", "Float32", "Real"):
        return float(value)
    return int(round(float(value)))


def element_name(name: str, element: int, shape: tuple[int, ...]) -> str:
    index, rest = [], element
    for extent in reversed(shape):
        index.append(rest % extent + 1)
        rest //= extent
    return f"{name}[{','.join(str(i) for i in reversed(index))}]"


def starts_of(start, size: int) -> list[float | None]:
    """The start values of a variable's elements (a space-separated list for an array)."""
    if start in (None, ""):
        return [None] * size
    parts = str(start).split()
    values = []
    for part in parts:
        lowered = part.lower()
        values.append(1.0 if lowered == "true" else 0.0 if lowered == "false" else float(part))
    return values if len(values) == size else (values * size)[:size] if len(values) == 1 else [None] * size




class VariableTable:
    """Every variable of ``description`` the bus can carry, array elements sized by the
    structural parameters (``structural``, else their start values)."""

    def __init__(self, description, structural: dict[str, float], file_name: str):
        self.file_name = file_name
        self.description = description
        self.structural = dict(structural)
        accessors = ACCESSORS[description.fmiVersion[0]]
        self.variables: dict[str, FmuVariable] = {}
        self.arrays: dict[str, str] = {}  # an array's name -> "Float64[3]"
        self.unmapped: dict[str, str] = {}  # a variable the bus cannot carry -> its type
        self.special: dict[int, FmuVariable] = {}
        # the values last set of every array (its start values first): an FMI 3.0 array is set
        # whole, and getters are not allowed before initialisation
        self.array_values: dict[int, list[float]] = {}
        for v in description.modelVariables:
            if v.type not in accessors:
                self.unmapped[v.name] = v.type
                continue
            unit = v.unit or (getattr(v.declaredType, "unit", None) if v.declaredType is not None else None)
            shape = tuple(self._extent(d) for d in (getattr(v, "dimensions", None) or []))
            size = int(np.prod(shape)) if shape else 1
            starts = starts_of(v.start, size)
            if not shape:
                self._add(FmuVariable(v.name, v.valueReference, v.causality, v.variability, starts[0], v.type,
                                      unit=unit))
                continue
            self.arrays[v.name] = f"{v.type}[{','.join(str(n) for n in shape)}]"
            self.array_values[v.valueReference] = [math.nan if x is None else x for x in starts]
            for element in range(size):
                self._add(FmuVariable(element_name(v.name, element, shape), v.valueReference, v.causality,
                                      v.variability, starts[element], v.type, element, size, unit=unit))

    def _extent(self, dimension) -> int:
        if dimension.start is not None:
            return int(dimension.start)
        variable = dimension.variable
        return int(self.structural.get(variable.name, variable.start))

    def _add(self, variable: FmuVariable) -> None:
        plain = variable.type in PLAIN and variable.element is None
        handle = variable.vr if plain else SPECIAL_BASE + len(self.special)
        variable = FmuVariable(**{**variable.__dict__, "handle": handle})
        self.variables[variable.name] = variable
        if not plain:
            self.special[handle] = variable

    def describe(self, name: str) -> str:
        """Why ``name`` is not a variable the bus can carry, and what there is instead."""
        if name in self.arrays:
            elements = [v.name for v in self.variables.values() if v.name.startswith(name + "[")]
            return (f"{self.file_name}: {name!r} is an array ({self.arrays[name]}): map its elements, "
                    f"{elements[0]} ... {elements[-1]}")
        if name in self.unmapped:
            return f"{self.file_name}: {name!r} is a {self.unmapped[name]} variable, which the bus (numbers) cannot carry"
        # arrays listed once, with their size, not element by element
        names = [v for v in self.variables if "[" not in v] + [f"{a}{self.arrays[a][self.arrays[a].index('['):]}"
                                                               for a in self.arrays]
        close = difflib.get_close_matches(name, [n.split("[")[0] for n in names], n=3, cutoff=0.6)
        hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
        listed = ", ".join(names[:20]) + (f" ... ({len(names)} in all)" if len(names) > 20 else "")
        return f"{self.file_name} has no variable {name!r}{hint}; it has {listed}"
