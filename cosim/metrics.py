"""The paper's error measures, Eq. (15)-(16).

    Delta_v = (1/N) * sum_i |v_ref(i) - v_est(i)|            (15)
    delta_v = 100 % * Delta_v(filter) / Delta_v(reference)    (16)

for v in w1, w2, ms, mL (per unit) and T2, taken relative to T2N (dimensionless, like
the paper's "[-]"). The reference of Eq. (16) is the MNEKF (the scenario's first
estimator unless ``reference`` says otherwise).
"""

from __future__ import annotations

import math

import numpy as np

VARIABLES = ("w1", "w2", "ms", "mL", "T2")


def mean_absolute_errors(columns: dict[str, np.ndarray], labels: list[str], T2N: float) -> dict:
    """``{label: {variable: Delta or None}}`` from recorded columns (``w1`` ... truth,
    ``LABEL.w1`` ... estimates)."""
    result = {}
    for label in labels:
        errors = {}
        for variable in VARIABLES:
            truth = columns.get(variable)
            estimate = columns.get(f"{label}.{variable}")
            if truth is None or estimate is None or len(truth) == 0 or np.all(np.isnan(truth)):
                errors[variable] = None
                continue
            scale = 1.0 / T2N if variable == "T2" else 1.0
            errors[variable] = float(np.mean(np.abs(np.asarray(truth) - np.asarray(estimate)))) * scale
        result[label] = errors
    return result


def relative_errors(absolute: dict, reference: str) -> dict:
    """Eq. (16) for every label against ``reference`` (in %)."""
    base = absolute[reference]
    result = {}
    for label, errors in absolute.items():
        result[label] = {}
        for variable, value in errors.items():
            denominator = base.get(variable)
            if value is None or denominator is None or denominator == 0 or not math.isfinite(denominator):
                result[label][variable] = None
            else:
                result[label][variable] = 100.0 * (value / denominator)
    return result


def table(absolute: dict, relative: dict) -> str:
    """The layout of the paper's Table 2: absolute errors, then relative ones."""
    width = max([len(label) for label in absolute] + [8])
    head = f"{'':<{width}} " + " ".join(f"{'Δ' + v:>10}" for v in VARIABLES)
    lines = [head]
    for label, errors in absolute.items():
        lines.append(f"{label:<{width}} " + " ".join(_number(errors[v]) for v in VARIABLES))
    lines.append(f"{'':<{width}} " + " ".join(f"{'δ' + v + ' [%]':>10}" for v in VARIABLES))
    for label, errors in relative.items():
        lines.append(f"{label:<{width}} " + " ".join(_percent(errors[v]) for v in VARIABLES))
    return "\n".join(lines)


def _number(value) -> str:
    return f"{'—':>10}" if value is None else f"{value:10.3e}"


def _percent(value) -> str:
    return f"{'—':>10}" if value is None else f"{value:10.2f}"
