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


CHUNK = 65536  # rows per partial sum; the same in memory and when streaming from disk


def mean_absolute_errors(columns: dict[str, np.ndarray], labels: list[str], T2N: float) -> dict:
    """``{label: {variable: Delta or None}}`` from columns in memory (``w1`` ... truth,
    ``LABEL.w1`` ... estimates); the same arithmetic as :func:`streamed_mean_absolute_errors`
    (each sum over at most ``CHUNK`` rows at a time, on the column differences), without
    stacking the columns into a table first: a sweep scores tens of thousands of runs."""
    rows = len(next(iter(columns.values()))) if columns else 0
    if rows > CHUNK:
        return streamed_mean_absolute_errors(_Table(columns, rows), labels, T2N)
    result = {}
    seen = {v: v in columns and bool(np.any(~np.isnan(np.asarray(columns[v], dtype=float)))) for v in VARIABLES}
    for label in labels:
        result[label] = {}
        for v in VARIABLES:
            estimate = columns.get(f"{label}.{v}")
            if estimate is None or not seen[v] or rows == 0:
                result[label][v] = None
                continue
            difference = np.asarray(columns[v], dtype=float) - np.asarray(estimate, dtype=float)
            result[label][v] = float(np.sum(np.abs(difference))) / rows * (1.0 / T2N if v == "T2" else 1.0)
    return result


def batch_mean_absolute_errors(truth: dict[str, np.ndarray], estimates: dict[str, np.ndarray], labels: list[str],
                               T2N: float) -> list[dict]:
    """Eq. (15) of ``R`` runs at once: ``truth[v]`` is ``(R, N)``, ``estimates["LABEL.v"]``
    ``(N, R)`` (a batched replay's columns); one :func:`mean_absolute_errors` result per run,
    the same numbers: each run's differences laid out contiguously and summed along the run
    (numpy's pairwise sum over the same ``N`` values in the same order)."""
    runs, rows = next(iter(truth.values())).shape if truth else (0, 0)
    if rows > CHUNK:  # the single-run path sums such runs chunk by chunk
        return [mean_absolute_errors({**{v: t[r] for v, t in truth.items()},
                                      **{n: e[:, r] for n, e in estimates.items()}}, labels, T2N) for r in range(runs)]
    seen = {v: np.any(~np.isnan(t), axis=1) for v, t in truth.items()}
    results = [{label: {} for label in labels} for _ in range(runs)]
    for label in labels:
        for v in VARIABLES:
            estimate = estimates.get(f"{label}.{v}")
            if estimate is None or v not in truth or rows == 0:
                for result in results:
                    result[label][v] = None
                continue
            sums = np.abs(np.subtract(truth[v], estimate.T, order="C")).sum(axis=1)
            scale = 1.0 / T2N if v == "T2" else 1.0
            for r, result in enumerate(results):
                result[label][v] = float(sums[r]) / rows * scale if seen[v][r] else None
    return results


class _Table:
    """Columns in memory as the chunks :func:`streamed_mean_absolute_errors` reads."""

    def __init__(self, columns: dict[str, np.ndarray], rows: int):
        self.data, self.columns, self.rows = columns, list(columns), rows

    def __len__(self) -> int:
        return self.rows

    def chunks(self, size):
        stacked = np.stack([np.asarray(self.data[n], dtype=float) for n in self.columns], axis=1)
        for start in range(0, self.rows, size):
            yield stacked[start:start + size]


def streamed_mean_absolute_errors(data, labels: list[str], T2N: float) -> dict:
    """Eq. (15) accumulated over the chunks of a recording (:class:`~cosim.run.recorder.RawTable`)."""
    index = {name: i for i, name in enumerate(data.columns)}
    pairs = [(label, v) for label in labels for v in VARIABLES if v in index and f"{label}.{v}" in index]
    sums = {pair: 0.0 for pair in pairs}
    truth_seen = {v: False for v in VARIABLES}
    for block in data.chunks(CHUNK):
        for label, v in pairs:
            truth = block[:, index[v]]
            truth_seen[v] = truth_seen[v] or bool(np.any(~np.isnan(truth)))
            sums[(label, v)] += float(np.sum(np.abs(truth - block[:, index[f"{label}.{v}"]])))
    result = {}
    for label in labels:
        result[label] = {}
        for v in VARIABLES:
            if (label, v) not in sums or not truth_seen[v] or len(data) == 0:
                result[label][v] = None
            else:
                result[label][v] = sums[(label, v)] / len(data) * (1.0 / T2N if v == "T2" else 1.0)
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
