"""What one key alone cannot say: the consistency between the keys of a scenario.

Names that only the FMUs can confirm (variables, bus signals) are checked when the run
is planned (:mod:`cosim.run.plan`), still before the first step.
"""

from __future__ import annotations

from .schema import Scenario
from .source import Document


def check_semantics(scenario: Scenario, document: Document) -> None:
    _check_duration(scenario, document)
    _check_estimators(scenario, document)
    _check_fmus(scenario, document)
    _check_true_T2(scenario, document)
    _check_recorded_noise(scenario, document)


# 10 million samples: 14 h at the paper's 5 ms, ten times the longest run the benchmarks time
# (an hour); its files take about 4 GB per 10 columns. A count beyond it is a step or a duration
# typed wrong far more often than a run anyone meant.
MAX_SAMPLES = 10_000_000


def _check_duration(scenario: Scenario, document: Document) -> None:
    samples = scenario.duration / scenario.step
    if abs(samples - round(samples)) > 1e-9 * max(1.0, samples):
        raise document.error(("duration",), f"expected a multiple of step = {scenario.step} s, got {scenario.duration}")
    if round(samples) > MAX_SAMPLES:
        raise document.error(("duration",), f"expected at most {MAX_SAMPLES:,} steps of {scenario.step:g} s "
                                            f"(cosim.scenario.checks.MAX_SAMPLES), got {round(samples):,}: "
                                            "check step and duration, or split the run")


def _check_estimators(scenario: Scenario, document: Document) -> None:
    seen = set()
    for i, estimator in enumerate(scenario.estimators):
        if estimator.name in seen:
            raise document.error(("estimators", i, "name"), f"expected a unique name, {estimator.name!r} is used twice")
        seen.add(estimator.name)
        n = estimator.members
        if n is None:  # an estimator FMU checks its resets when it is opened
            continue
        for j, reset in enumerate(getattr(estimator, "resets", [])):
            for number in reset.filters:
                if number > n:
                    raise document.error(("estimators", i, "resets", j, "filters"),
                                         f"expected filter numbers from 1 to {n}, got {number}")


def _check_fmus(scenario: Scenario, document: Document) -> None:
    plant = scenario.plant
    names = ([plant.instance_name] if plant.kind == "fmu" else []) + [c.name for c in scenario.components]
    for i, component in enumerate(scenario.components):
        if names.count(component.name) > 1:
            raise document.error(("components", i, "name"), f"expected a name used once, {component.name!r} is taken")
        if plant.kind == "recording":
            raise document.error(("components",), "expected no further FMUs when the plant is a recording")
    if scenario.order is not None and sorted(scenario.order) != sorted(names):
        raise document.error(("order",), f"expected each of {names} exactly once, got {scenario.order}")


# A load time constant beyond 1000 T2N (or below T2N / 1000) is no drive's: a load inertia a
# thousand times the rated one. The filters' interval (inv_T2_bounds) is far narrower.
T2_RANGE_T2N = (1e-3, 1e3)


def _time_constant_problem(value: float, T2N: float) -> str | None:
    low, high = (bound * T2N for bound in T2_RANGE_T2N)
    if not low <= value <= high:
        return (f"expected a load time constant from {low:g} to {high:g} s ({T2_RANGE_T2N[0]:g} to "
                f"{T2_RANGE_T2N[1]:g} T2N), got {value:g}")
    return None


def _check_true_T2(scenario: Scenario, document: Document) -> None:
    plant, name = scenario.plant, scenario.truth.T2
    if isinstance(name, float) and _time_constant_problem(name, scenario.T2N):
        raise document.error(("truth", "T2"), _time_constant_problem(name, scenario.T2N))
    if plant.kind != "fmu" or not isinstance(name, str) or plant.mechanics:
        return  # with plant.mechanics the parameter is an inertia, converted when the FMU is opened
    if name in plant.parameters and _time_constant_problem(plant.parameters[name], scenario.T2N):
        raise document.error(("plant", "parameters", name), _time_constant_problem(plant.parameters[name], scenario.T2N))
    for j, event in enumerate(plant.events):
        for key, value in event.set.items():
            if key == name and _time_constant_problem(value, scenario.T2N):
                raise document.error(("plant", "events", j, "set", key), _time_constant_problem(value, scenario.T2N))
        if event.time > scenario.duration:
            raise document.error(("plant", "events", j, "time"), f"expected a time within the duration {scenario.duration} s")


def _check_recorded_noise(scenario: Scenario, document: Document) -> None:
    """Noise on a recording's measurements is added only when asked: they carry their own."""
    if scenario.plant.kind != "recording" or scenario.noise.add_to_recording:
        return
    for name, std in scenario.noise.std.items():
        if std > 0:
            raise document.error(("noise", "std", name),
                                 "expected no added noise on a recording, whose measurements carry their own; "
                                 "set noise.add_to_recording: true to add this noise on top of them")
