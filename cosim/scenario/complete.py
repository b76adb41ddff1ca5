"""What a scenario leaves to the data: settings filled in from the run's own noise and files.

After validation, these values may still be open:

- ``duration`` left out with a recording: the whole recording, ``(rows - 1) * step``;
- ``delay: sensor`` in an estimator's filter: the samples its measured speed lags its torque,
  from the sensors (:func:`declared_delay`); ``speed: sensor``: ``averaged`` where the sensors
  declare an encoder on its speed, else ``sampled``;
- ``R: auto`` in an estimator's filter: the variance of the noise on its ``y``. In a
  co-simulation that is the declared ``noise.std`` of that signal squared, with what its
  sensor adds (:func:`sensor_variance`; a noise-free co-simulation gets ``NOISE_FREE_R``); on a
  recording it is read off the measured column
  by :func:`estimators.measurement_noise_variance` over the replayed samples, plus the
  declared noise when ``noise.add_to_recording`` asks for it on top.

The completed scenario is the one that runs and that ``scenario.resolved.yaml`` shows.
"""

from __future__ import annotations

import math
from pathlib import Path

from estimators import EstimatorConfigError, measurement_noise_variance

from ..fmi.recording import MissingColumn, Recording
from .schema import DEFAULT_OUTPUT_LIMIT, PLANT_PARAMETERS, Scenario
from .source import Document

# R for a co-simulation without measurement noise: (1e-4 pu)^2, the resolution of a good
# speed measurement. A filter that trusts an exact signal completely (R -> 0) only gains
# round-off; this keeps its gain finite.
NOISE_FREE_R = 1e-8


def complete(scenario: Scenario, document: Document) -> Scenario:
    scenario = _plant_time_constants(scenario, document)
    recording = read_recording(scenario, document) if scenario.plant.kind == "recording" else None
    if scenario.duration is None:
        if recording is None:
            raise document.error(("duration",), "expected the run's duration in seconds (a multiple of step); "
                                                "only a recording may leave it out, to replay all of it")
        rows = len(recording.columns["time"])
        scenario = scenario.model_copy(update={"duration": max(rows - 1, 1) * scenario.step})
    if not any(_auto_R(e) or _from_sensors(e) for e in scenario.estimators):
        return scenario
    estimators = []
    for i, spec in enumerate(scenario.estimators):
        resolved = {}
        if _auto_R(spec):
            resolved["R"] = _noise_variance(scenario, document, recording, i, spec.inputs.y)
        if getattr(getattr(spec, "filter", None), "delay", None) == "sensor":
            resolved["delay"] = declared_delay(scenario, document, spec.inputs)
        if getattr(getattr(spec, "filter", None), "speed", None) == "sensor":
            sensor = scenario.sensors.get(spec.inputs.y)
            resolved["speed"] = "averaged" if sensor is not None and sensor.encoder is not None else "sampled"
        if resolved:
            spec = spec.model_copy(update={"filter": spec.filter.model_copy(update=resolved)})
        estimators.append(spec)
    return scenario.model_copy(update={"estimators": estimators})


def _plant_time_constants(scenario: Scenario, document: Document) -> Scenario:
    """``T1: plant`` / ``Tc: plant`` in a filter: the plant's, from ``plant.mechanics``
    (inertias and stiffness through ``plant.base``; :mod:`cosim.fmi.mechanics`)."""
    wanted = [(i, k) for i, spec in enumerate(scenario.estimators) for k in ("T1", "Tc")
              if getattr(getattr(spec, "filter", None), k, None) == "plant"]
    components = [(j, name) for j, c in enumerate(scenario.components) for name, v in c.parameters.items()
                  if v == "plant"]
    if not wanted and not components:
        return scenario
    from ..fmi.mechanics import MechanicsError, plant_mechanics
    from ..fmi.runtime import PlantError, read_description
    from ..fmi.variables import VariableTable

    where = ("estimators", wanted[0][0], "filter", wanted[0][1]) if wanted else \
        ("components", components[0][0], "parameters", components[0][1])
    if scenario.plant.kind != "fmu":
        raise document.error(where, "expected a time constant in s: 'plant' needs a plant FMU")
    path = Path(document.file).resolve().parent / scenario.plant.fmu
    try:
        table = VariableTable(read_description(path), scenario.plant.parameters, path.name)
        mechanics = plant_mechanics(table, scenario.plant)
    except PlantError as exc:
        raise document.error(("plant", "fmu"), str(exc)) from None
    except MechanicsError as exc:
        raise document.error(("plant",) + exc.key, str(exc)) from None
    estimators = list(scenario.estimators)
    for i, k in wanted:
        if not math.isfinite(mechanics.values.get(k, math.nan)):
            raise document.error(("estimators", i, "filter", k), f"expected a time constant in s: 'plant' needs "
                                 f"plant.mechanics.{k} (the FMU parameter that is {k})")
        spec = estimators[i]
        estimators[i] = spec.model_copy(update={"filter": spec.filter.model_copy(update={k: mechanics.values[k]})})
    updated = list(scenario.components)
    for j, name in components:
        which = PLANT_PARAMETERS[name]
        if not math.isfinite(mechanics.values.get(which, math.nan)):
            raise document.error(("components", j, "parameters", name), f"expected a number: 'plant' needs "
                                 f"plant.mechanics.{which} (the FMU parameter that is {which})")
        component = updated[j]
        updated[j] = component.model_copy(update={"parameters": {**component.parameters,
                                                                 name: mechanics.values[which]}})
    return scenario.model_copy(update={"estimators": estimators, "components": updated})


def _auto_R(spec) -> bool:
    """An in-process estimator whose R is left to the data (an estimator FMU has no filter spec)."""
    return getattr(getattr(spec, "filter", None), "R", None) == "auto"


def _from_sensors(spec) -> bool:
    """An in-process estimator that takes its measurement delay or its speed's kind from the
    sensors (``delay: sensor``, ``speed: sensor``)."""
    return "sensor" in (getattr(getattr(spec, "filter", None), "delay", None),
                        getattr(getattr(spec, "filter", None), "speed", None))


def declared_delay(scenario: Scenario, document: Document, inputs) -> int:
    """The samples by which an estimator's measured ``y`` lags its torque ``u``, as the
    scenario's sensors declare them: ``sensors.<y>.delay - sensors.<u>.delay``. A torque later
    than the speed would need the filters to see the future: an error at the torque's key."""
    lag = {name: scenario.sensors[name].delay if name in scenario.sensors else 0 for name in (inputs.u, inputs.y)}
    delay = lag[inputs.y] - lag[inputs.u]
    if delay < 0:
        raise document.error(("sensors", inputs.u, "delay"),
                             f"expected at most the delay of {inputs.y!r} ({lag[inputs.y]} samples): the filters "
                             f"pair each speed with the torque of its own sample, which would come {-delay} "
                             f"sample{'s' * (delay < -1)} after the speed")
    return delay


def read_recording(scenario: Scenario, document: Document) -> Recording:
    """The scenario's recording, read with its column map; a problem is a scenario error at its key."""
    path = Path(document.file).resolve().parent / scenario.plant.recording
    if not path.is_file():
        found = "is a folder" if path.is_dir() else "not found"
        raise document.error(("plant", "recording"), f"expected an existing CSV or MAT file, {path} {found}")
    try:
        # the limit an FMU's outputs are held to: beyond it a logged value is no drive's
        return Recording.read(path, recording_columns(scenario), limit=DEFAULT_OUTPUT_LIMIT)
    except MissingColumn as exc:
        raise document.error(("plant", "columns", exc.role) if exc.role in scenario.plant.columns else ("plant", "columns"),
                             f"{exc} ({path.name})") from None
    except ValueError as exc:
        raise document.error(("plant", "recording"), f"{path.name}: {exc}") from None
    except Exception as exc:  # a file that is no CSV or MAT file at all
        raise document.error(("plant", "recording"), f"expected a CSV or MAT file, {path.name} cannot be read ({exc})") from None


def recording_columns(scenario: Scenario) -> dict[str, str]:
    """The recording's role -> column map, with ``truth.mL`` as the load torque's column when
    the file names one (for a recording, the truth is a column of it)."""
    names = dict(scenario.plant.columns)
    if "mL" in scenario.truth.model_fields_set and scenario.truth.mL and "mL" not in names:
        names["mL"] = scenario.truth.mL
    return names


def sensor_variance(scenario: Scenario, y: str) -> float:
    """The variance a sensor of ``y`` adds in a co-simulation (:mod:`cosim.run.sensors`): its
    white noise, and an encoder's quantization as if it were white: the count difference of two
    angles each rounded down by a uniform fraction of a count, ``q^2 / 6`` for the speed
    quantum ``q`` (white only roughly: successive differences share an angle's rounding)."""
    sensor = scenario.sensors.get(y)
    if sensor is None:
        return 0.0
    quantization = 0.0 if sensor.encoder is None else sensor.encoder.quantum(scenario.step) ** 2 / 6
    return sensor.noise ** 2 + quantization


def _noise_variance(scenario: Scenario, document: Document, recording: Recording | None, i: int, y: str) -> float:
    declared = scenario.noise.std.get(y, 0.0) ** 2
    if not math.isfinite(declared):
        raise document.error(("estimators", i, "filter", "R"), f"expected a number: R: auto squares noise.std.{y}, "
                                                               f"{scenario.noise.std[y]:g}, which has no finite square")
    if recording is None:
        declared += sensor_variance(scenario, y)
        return declared if declared > 0 else NOISE_FREE_R
    role = "w1_measured" if y == "w1" and "w1_measured" in recording.columns else y
    if role not in recording.columns:
        raise document.error(("estimators", i, "filter", "R"),
                             f"expected a number: R: auto reads the noise off the recorded {y!r}, which this "
                             f"recording does not have")
    samples = recording.columns[role][: scenario.samples]
    added = declared if scenario.noise.add_to_recording else 0.0
    # a count difference varies by whole quanta: where the speed is steady for a while the
    # differences read off may be all zero, but the quantization is there (sensor_variance)
    quantized = sensor_variance(scenario, y) if scenario.sensors.get(y) is not None else 0.0
    try:
        return max(measurement_noise_variance(samples), quantized) + added
    except EstimatorConfigError as exc:  # too short a recording to read its noise off
        raise document.error(("estimators", i, "filter", "R"), f"R: auto cannot be used: {exc}; give R "
                                                               "as a number") from None
