"""Comparison bounds between two implementations, derived from the computation.

Two correct implementations of one recursion (numpy and the C kernel, ours and FilterPy,
an in-process estimator and the same kernel compiled into an FMU) differ by their
rounding: each step of each commits relative errors of order ``u = 2**-53`` in every
quantity, and the recursion carries them on. How far is a property of the recursion,
not of a CPU, so it is measured on the reference itself:

1. **Its conditioning.** The reference is rerun with every input sample moved by one unit
   in the last place (random sign, seeded), and rerun with every filter's covariance moved by
   one unit in the last place at every prediction (the covariance path, which the inputs
   hardly excite, feeds the gains and the GLR tests' information, whose inverse at a change's
   correction amplifies most where two jumps' signatures are alike); ``s_f``, the largest
   change of field ``f`` on its own scale, is how the recursion amplifies a one-ulp error
   entering each step. A likelihood bank's weights amplify most among the estimators without
   change detection (exponentials of summed log-likelihoods).
2. **What the inputs do not excite.** A covariance hardly depends on the data, so a
   perturbed input does not move it; its rounding errors still add up, at most like a
   random walk over the ``N`` steps: ``u * sqrt(N)``.
3. **The roundings of one step.** One filter step of the 5-state model chains about 50
   roundings that can reach one entry (the transition, ``F P F^T``, the gain, the Joseph
   update: products of 5-term sums, each ``5u``) — so each implementation's error per
   step is at most ``ROUNDINGS_PER_STEP = 64`` times the one-ulp perturbation of 1.

The bound of field ``f`` is ``ROUNDINGS_PER_STEP * max(s_f, u * sqrt(N))`` on the field's
own scale. It holds for any order of the sums, any SIMD width, with or without fused
multiply-adds, because each of those changes the error of a step, not how the recursion
carries it; CI runs the suite a second time with numpy's SIMD kernels and OpenBLAS's
core type changed and the C compiled with contraction into FMAs (``.ci/run``).
"""

from __future__ import annotations

from contextlib import contextmanager
from types import SimpleNamespace
from typing import Callable, Iterable

import numpy as np

UNIT_ROUNDOFF = np.finfo(float).eps / 2
ROUNDINGS_PER_STEP = 64


def scale_error(a, b) -> float:
    """``max |a - b| / max |b|``: the difference on the array's own scale (states pass
    through zero, where an element-wise relative error means nothing)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def ulp_perturbed(values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``values`` each moved by one unit in the last place, up or down at random."""
    values = np.asarray(values, dtype=float)
    return np.where(rng.random(values.shape) < 0.5, np.nextafter(values, -np.inf), np.nextafter(values, np.inf))


@contextmanager
def covariances_perturbed(rng: np.random.Generator):
    """Within it, the numpy bank (:class:`estimators.FilterBank`) moves every covariance entry
    by one unit in the last place, up or down at random, after each prediction: the rounding a
    step commits on the covariance path, as an input of the recursion."""
    from estimators.bank import FilterBank

    predict = FilterBank.predict

    def perturbed(self, u, q_load=None):
        predict(self, u, q_load)
        P = ulp_perturbed(self.P, rng)
        self.P = 0.5 * (P + P.transpose(0, 2, 1))  # still symmetric, as every covariance of the bank

    FilterBank.predict = perturbed
    try:
        yield
    finally:
        FilterBank.predict = predict


def reference_and_bounds(run: Callable[..., object], inputs: tuple[np.ndarray, ...], fields: Iterable[str],
                         seed: int = 0, repeats: int = 2) -> tuple[object, dict[str, float]]:
    """``run(*inputs)`` and the bound of each of its ``fields`` (see the module's docstring).

    ``run`` is the reference implementation; it returns an object with the fields as
    attributes. ``repeats`` runs on perturbed inputs and one on perturbed covariances (seeded)
    give the conditioning.
    """
    fields = tuple(fields)
    reference = run(*inputs)
    rng = np.random.default_rng(seed)
    sensitivity = dict.fromkeys(fields, 0.0)
    for repeat in range(repeats):
        runs = [run(*(ulp_perturbed(x, rng) for x in inputs))]
        if repeat == 0:  # one covariance path moved: its excitation does not depend on the signs' draw
            with covariances_perturbed(rng):
                runs.append(run(*inputs))
        for perturbed in runs:
            for field in fields:
                sensitivity[field] = max(sensitivity[field],
                                         scale_error(getattr(perturbed, field), getattr(reference, field)))
    steps = len(np.asarray(inputs[0]))
    walk = UNIT_ROUNDOFF * np.sqrt(steps)
    return reference, {field: ROUNDINGS_PER_STEP * max(sensitivity[field], walk) for field in fields}


def derived_bounds(run: Callable[..., object], inputs: tuple[np.ndarray, ...], fields: Iterable[str],
                   seed: int = 0, repeats: int = 2) -> dict[str, float]:
    """The bounds of :func:`reference_and_bounds`, without the reference."""
    return reference_and_bounds(run, inputs, fields, seed, repeats)[1]


def estimator_bounds(estimator_factory: Callable[[], object], inputs: tuple[np.ndarray, ...],
                     fields: Iterable[str] = ()) -> tuple[object, dict[str, float], dict[str, float]]:
    """``(reference, bounds, column bounds)`` from one set of runs of the reference estimator
    ``estimator_factory()`` on ``inputs``: its result, the bounds of the result's ``fields``,
    and those of each of its columns (``Reporting.trajectory_columns`` of the run), each on
    its own scale: what a column sampled online may differ by between two implementations."""
    fields = tuple(fields)
    columns = [c for c in estimator_factory().columns if not c.endswith(".change")]

    def run(*args):
        estimator = estimator_factory()
        result = estimator.run(*args)
        outcome = SimpleNamespace(result=result, **{f: getattr(result, f) for f in fields})
        for column, values in estimator.trajectory_columns(result).items():
            setattr(outcome, "column " + column, values)
        return outcome

    reference, bounds = reference_and_bounds(run, inputs, fields + tuple("column " + c for c in columns))
    return (reference.result, {f: bounds[f] for f in fields},
            {c: bounds["column " + c] for c in columns})


def column_bounds(estimator_factory: Callable[[], object], inputs: tuple[np.ndarray, ...]) -> dict[str, float]:
    """The column bounds of :func:`estimator_bounds`."""
    return estimator_bounds(estimator_factory, inputs)[2]


def assert_agree(got, expected, bounds: dict[str, float], what: str) -> None:
    """Every field of ``got`` within its bound of ``expected`` (on the field's scale)."""
    for field, bound in bounds.items():
        error = scale_error(getattr(got, field), getattr(expected, field))
        assert error <= bound, f"{what}: {field} differs by {error:.2e} (bound {bound:.2e} from the computation)"


def assert_fmu_rounds_like_the_kernel(got: np.ndarray, expected: np.ndarray, reference: Callable[..., object],
                                      inputs: tuple[np.ndarray, ...], names: list[str]) -> None:
    """An estimator FMU's columns ``got`` against the in-process native estimator's
    ``expected`` (``(N, columns)`` each): bit for bit when both are built with the kernel's own
    flags (one kernel, one rounding); under other flags (CI's second pass contracts into
    FMAs, and the FMU's translation unit and the extension may contract differently) within
    the computation's bound, derived on ``reference`` (the numpy estimator's replay)."""
    import os

    if not os.environ.get("MNEKF_CFLAGS", "").strip():
        assert np.array_equal(got, expected)
        return
    bounds = derived_bounds(reference, inputs, ("x", "T2", "members", "weights"))
    for j in range(got.shape[1]):
        assert scale_error(got[:, j], expected[:, j]) <= max(bounds.values()), names[j]
