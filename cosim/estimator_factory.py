"""Build the estimators of a scenario from their validated specs.

The estimators check their own arguments (symmetry and definiteness of Q and P0, bounds
...); their :class:`~estimators.EstimatorConfigError` is turned here into a scenario
error that points at the key in the file.
"""

from __future__ import annotations

import numpy as np

from estimators import IMM, MMAE, MNEKF, NEKF, EstimatorConfigError, FilterConfig, Reset

from .scenario import FilterSpec, ImmSpec, MmaeSpec, MnekfSpec, NekfSpec, Scenario
from .yaml_source import Document

FILTER_KEYS = {"T1", "Tc", "Ts", "Q", "R", "P0", "discretisation", "substeps", "inv_T2_bounds"}


def filter_config(spec: FilterSpec, Ts: float) -> FilterConfig:
    return FilterConfig(
        T1=spec.T1,
        Tc=spec.Tc,
        Ts=Ts,
        Q=np.array(spec.Q, dtype=float),
        R=spec.R,
        P0=np.array(spec.P0, dtype=float),
        discretisation=spec.discretisation,
        substeps=spec.substeps,
        inv_T2_bounds=tuple(spec.inv_T2_bounds),
    )


def build_estimator(spec, Ts: float):
    config = filter_config(spec.filter, Ts)
    resets = tuple(Reset(r.time, tuple(r.filters)) for r in getattr(spec, "resets", []))
    if isinstance(spec, NekfSpec):
        return NEKF(config, spec.initial_T2, name=spec.name)
    if isinstance(spec, MnekfSpec):
        return MNEKF(config, spec.initial_T2, gamma=spec.gamma, beta=spec.beta, error_source=spec.error_source,
                     error_floor=spec.error_floor, resets=resets, name=spec.name)
    if isinstance(spec, MmaeSpec):
        return MMAE(config, spec.initial_T2, weight_floor=spec.weight_floor, resets=resets, name=spec.name)
    if isinstance(spec, ImmSpec):
        return IMM(config, spec.initial_T2, transition=spec.transition, resets=resets, name=spec.name)
    raise TypeError(type(spec))


def build_estimators(scenario: Scenario, document: Document) -> list:
    built = []
    for i, spec in enumerate(scenario.estimators):
        try:
            built.append(build_estimator(spec, scenario.step))
        except EstimatorConfigError as error:
            argument = error.argument.split(".")[0].split(",")[0]
            path = ("estimators", i, "filter", argument) if argument in FILTER_KEYS else ("estimators", i, argument)
            if argument == "Ts":
                path = ("step",)
            raise document.error(path, f"expected {error.expected}") from None
    return built
