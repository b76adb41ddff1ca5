"""The FMU's variables as the exporters describe them, and C literals for their values
(no sympy: shared by the Modelica exporter and the estimator FMU)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class ScalarVariable:
    """One entry of the FMU's ModelVariables, in value-reference order."""

    name: str
    vr: int
    kind: str  # a key of KINDS
    start: float | None
    unit: str | None
    description: str
    min: float | None = None
    max: float | None = None
    state_index: int | None = None  # for derivatives: 1-based index of their state
    is_output: bool = False  # a state that is also an output of the model

    @property
    def causality(self) -> str:
        if self.is_output:
            return "output"
        return {
            "tunable": "parameter",
            "fixed": "parameter",
            "calculated": "calculatedParameter",
            "input": "input",
            "output": "output",
        }.get(self.kind, "local")

    @property
    def variability(self) -> str:
        return {"tunable": "tunable", "fixed": "fixed", "calculated": "tunable"}.get(
            self.kind, "continuous"
        )

    @property
    def initial(self) -> str | None:
        if self.kind in ("tunable", "fixed", "state"):
            return "exact"
        if self.kind == "input":
            return None
        return "calculated"


def c_double(value: float) -> str:
    if not math.isfinite(value):
        raise ValueError(f"non-finite start value {value}")
    text = repr(float(value))
    return text if any(c in text for c in ".eE") else text + ".0"
