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


def _check_duration(scenario: Scenario, document: Document) -> None:
    samples = scenario.duration / scenario.step
    if abs(samples - round(samples)) > 1e-9 * max(1.0, samples):
        raise document.error(("duration",), f"expected a multiple of step = {scenario.step} s, got {scenario.duration}")
    if round(samples) > 100_000_000:
        raise document.error(("duration",), f"expected at most 100 000 000 steps, got {round(samples)}")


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


def _check_true_T2(scenario: Scenario, document: Document) -> None:
    plant, name = scenario.plant, scenario.truth.T2
    if plant.kind != "fmu" or not name:
        return
    if name in plant.parameters and plant.parameters[name] <= 0:
        raise document.error(("plant", "parameters", name), f"expected a load time constant > 0, got {plant.parameters[name]}")
    for j, event in enumerate(plant.events):
        for key, value in event.set.items():
            if key == name and value <= 0:
                raise document.error(("plant", "events", j, "set", key), f"expected a load time constant > 0, got {value}")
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
