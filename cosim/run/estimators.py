"""Build the estimators of a scenario from their validated specs.

The estimators check their own arguments (symmetry and definiteness of Q and P0, bounds
...); their :class:`~estimators.EstimatorConfigError` is turned here into a scenario
error that points at the key in the file.
"""

from __future__ import annotations

from pathlib import Path

from estimators import EstimatorConfigError

from ..scenario import Document, Scenario

FILTER_KEYS = {"T1", "Tc", "Tc_tolerance", "Ts", "Q", "R", "P0", "discretisation", "substeps", "inv_T2_bounds"}


def build_estimators(scenario: Scenario, document: Document) -> list:
    """The scenario's estimators as a run judges them (with their shaft checks); on a bad
    one, those built are closed and the error points at its key. Estimator FMUs are opened
    here: close them with :func:`close_estimators`."""
    built = []
    base = Path(document.file).resolve().parent
    try:
        for i, spec in enumerate(scenario.estimators):
            try:
                built.append(spec.build(scenario.step, base, checked=True))
            except EstimatorConfigError as error:
                argument = error.argument.split(".")[0].split(",")[0]
                path = ("estimators", i, "filter", argument) if argument in FILTER_KEYS else ("estimators", i, argument)
                if argument == "Ts":
                    path = ("step",)
                raise document.error(path, f"expected {error.expected}") from None
    except BaseException:
        close_estimators(built)
        raise
    return built


def close_estimators(estimators: list) -> None:
    """Release what the estimators hold (an estimator FMU's instance and folder)."""
    for estimator in estimators:
        estimator.close()
