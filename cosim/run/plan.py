"""The plan of a run: every name of the scenario resolved to a place, once, before the first step.

Built from the validated scenario and the estimators, it holds

- the signal sources;
- the plant stage (:mod:`cosim.run.plant`): the FMUs opened, bound and initialised, or
  the recording;
- the bus (:mod:`cosim.run.bus`) with a slot for every signal, FMU output, true value and
  fused estimate, and a hidden slot per noisy signal for the measured copy the
  estimators see;
- the layout of the recorded row, as named slices;
- each estimator's input slots and its slice of the row.

A name that is not on the bus (an FMU input, a connection, the truth, the noise or an
estimator input) is a :class:`~cosim.scenario.ScenarioError` at its key and line that
lists the names there are; the loop never looks a name up.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimators import ESTIMATE_FIELDS

from ..scenario import Document, Scenario
from .bus import Bus, Layout
from .plant import TRUTH, FmuStage, RecordingStage, fmu_stage, recording_stage
from .sensors import Encoder, Sensor, sensor_seed
from .signals import build_signal


@dataclass
class EstimatorBinding:
    """An estimator with the slots of its inputs and the places of its outputs."""

    estimator: object
    u_slot: int
    y_slot: int
    row: slice  # all its columns (fused, then members)
    fused: slice  # its fused estimate on the bus


@dataclass
class Plan:
    scenario: Scenario
    signals: dict  # name -> source with values(t)
    signal_slots: np.ndarray
    stage: FmuStage | RecordingStage
    bus: Bus
    truth_slots: np.ndarray
    output_slots: np.ndarray  # FMU outputs published under names of their own (not the truth's)
    noisy_slots: np.ndarray  # the bus slots of the noisy signals
    measured_slots: np.ndarray  # where their measured copies are kept
    noise_std: np.ndarray
    sensors: list  # (index among the measured copies, Sensor): made as the scenario's sensors measure them
    layout: Layout
    columns: dict  # group name -> slice of the row: signals, truth, outputs, measured
    estimators: list[EstimatorBinding]

    def new_values(self) -> np.ndarray:
        """The bus's values at the start: 0.0 in every slot and the measured copies, NaN in
        the last slot, which stands for "no source" (index -1)."""
        values = np.zeros(len(self.bus) + len(self.measured_slots) + 1)
        values[-1] = np.nan
        return values

    @property
    def plant_info(self) -> dict:
        return self.stage.info

    def close(self) -> None:
        self.stage.close()


def build_plan(scenario: Scenario, document: Document, estimators: list) -> Plan:
    """Resolve and check every name of the scenario; opens (and on failure closes) the FMUs."""
    base = Path(document.file).resolve().parent
    signals = _signals(scenario, document, base)
    bus = Bus()
    signal_slots = np.array([bus.add(name) for name in signals], dtype=int)
    fused = {}
    for estimator in estimators:
        slots = [bus.add(f"{estimator.name}.{f}") for f in ESTIMATE_FIELDS]
        fused[estimator.name] = slice(slots[0], slots[-1] + 1)
    estimates = {f"{e.name}.{f}" for e in estimators for f in ESTIMATE_FIELDS}
    if scenario.plant.kind == "recording":
        stage = recording_stage(scenario, document, base)
    else:
        stage = fmu_stage(scenario, document, base, bus, estimates)
    try:
        written = set(bus.slots) | stage.truth_names()  # what something writes before the truth's slots exist
        truth_slots = np.array([bus.add(name) for name in TRUTH], dtype=int)
        outputs = _own_outputs(scenario)
        output_slots = np.array([bus.slots[name] for name in outputs], dtype=int)
        noisy = _noisy_signals(scenario, document, bus)
        noisy += [name for name in _sensed_signals(scenario, document, bus) if name not in noisy]
        sources = {name: bus.slots[name] for name in noisy}
        if stage.measured is not None:
            # the recorded measurement of w1 is its measured copy (plus noise only if asked for)
            stage.measured_slot = sources["w1"] = bus.add("recording.w1_measured")
            noisy = list(sources)
        noisy_slots = np.array([sources[name] for name in noisy], dtype=int)
        measured_slots = np.arange(len(bus), len(bus) + len(noisy), dtype=int)  # hidden: no name on the bus
        layout = Layout()
        columns = {
            "signals": layout.add(list(signals)),
            "truth": layout.add(list(TRUTH)),
            "outputs": layout.add(outputs),
            "measured": layout.add([f"{n}_measured" for n in noisy]),
        }
        seen = {**bus.slots, **dict(zip(noisy, measured_slots.tolist()))}
        bindings = [EstimatorBinding(estimator, *_input_slots(spec, i, document, bus, seen, written),
                                     layout.add(estimator.columns),
                                     fused[estimator.name])
                    for i, (spec, estimator) in enumerate(zip(scenario.estimators, estimators))]
    except BaseException:
        stage.close()
        raise
    noise_std = np.array([scenario.noise.std.get(n, 0.0) for n in noisy])
    sensors = [] if scenario.plant.kind == "recording" else _sensors(scenario, document, bus, noisy)
    return Plan(scenario, signals, signal_slots, stage, bus, truth_slots, output_slots, noisy_slots, measured_slots,
                noise_std, sensors, layout, columns, bindings)


def _sensed_signals(scenario: Scenario, document: Document, bus: Bus) -> list[str]:
    """The bus signals the scenario's sensors measure (each gets a measured copy)."""
    for name in scenario.sensors:
        if name not in bus or "." in name:
            raise document.error(("sensors", name), "expected a signal the estimators see: w1, w2, ms, me, mL or a "
                                                    f"signal name; the bus has {_plain_names(bus)}")
    return list(scenario.sensors)


def _sensors(scenario: Scenario, document: Document, bus: Bus, measured: list[str]) -> list:
    """The sensors of an FMU plant's signals, each at its measured copy's index, seeded from
    ``noise.seed`` (a stream of their own: the noise's draws are those of a run without them)."""
    rng = sensor_seed(scenario.noise.seed)
    sensors = []
    for name, spec in scenario.sensors.items():
        encoder = None
        if spec.encoder is not None:
            angle = spec.encoder.angle
            if angle is not None and (angle not in bus or "." in angle):
                raise document.error(("sensors", name, "encoder", "angle"), "expected a bus signal of the motor "
                                     f"angle (rad), an FMU output such as phi1; the bus has {_plain_names(bus)}")
            encoder = Encoder(spec.encoder.counts_per_rev, spec.encoder.w_base, scenario.step,
                              spec.encoder.quantum(scenario.step), float(rng.uniform(0, 2 * np.pi)),
                              None if angle is None else bus.slots[angle])
        sensors.append((measured.index(name), Sensor(encoder, spec.noise, spec.delay, rng)))
    return sensors


def _own_outputs(scenario: Scenario) -> list[str]:
    """The bus names of FMU outputs beyond the truth's (``w1 w2 ms me``), in the order the
    scenario lists them: recorded like the truth (e.g. the T2 an adaptive controller uses)."""
    if scenario.plant.kind == "recording":
        return []
    names = [name for unit in (scenario.plant, *scenario.components) for name in unit.outputs]
    return [name for name in dict.fromkeys(names) if name not in TRUTH]


def _noisy_signals(scenario: Scenario, document: Document, bus: Bus) -> list[str]:
    for name in scenario.noise.std:
        if name not in bus or "." in name:
            raise document.error(("noise", "std", name), "expected a recorded signal: w1, w2, ms, me, mL or a signal "
                                                         f"name; the bus has {_plain_names(bus)}")
    return [name for name, std in scenario.noise.std.items() if std > 0]


def _input_slots(spec, i: int, document: Document, bus: Bus, seen: dict[str, int], written: set[str]) -> tuple[int, int]:
    """The slots of an estimator's ``u`` and ``y``: a noisy signal is seen as its measured
    copy. A truth name nothing writes (``me`` with no FMU output or column mapped to it) is
    an error here, not an estimator fed NaN."""
    slots = []
    for key in ("u", "y"):
        source = getattr(spec.inputs, key)
        if source not in bus or "." in source:
            raise document.error(("estimators", i, "inputs", key),
                                 f"expected a signal, an FMU output or a true value, got {source!r}; "
                                 f"the bus has {_plain_names(bus)}")
        if source not in written:
            raise document.error(("estimators", i, "inputs", key),
                                 f"nothing writes {source!r}: no signal, FMU output or recorded column is mapped "
                                 f"to it; the values written are {', '.join(sorted(n for n in written if '.' not in n))}")
        slots.append(seen[source])
    return slots[0], slots[1]


def _plain_names(bus: Bus) -> str:
    """The bus names that are not estimates (``NAME.field``)."""
    return ", ".join(n for n in bus.names() if "." not in n)


def _signals(scenario: Scenario, document: Document, base: Path) -> dict:
    signals = {}
    for name, spec in scenario.signals.items():
        try:
            signals[name] = build_signal(spec, base)
        except FileNotFoundError as exc:
            raise document.error(("signals", name, "file"), f"expected an existing CSV file, {exc.filename} not found") from None
        except KeyError as exc:
            raise document.error(("signals", name), f"expected a CSV with a column {exc.args[0]!r}") from None
        except ValueError as exc:
            raise document.error(("signals", name, "file"), str(exc)) from None
    return signals
