"""The plant side of a planned run: the scenario's FMUs on the bus, or a recording.

Both stages have one interface for the loop (:mod:`cosim.run.loop`):

``publish(k, t, values)``
    write the plant's values of sample ``k`` to the bus: for FMUs, in the scenario's
    ``order``, apply the parameter events due, the connections (from ``k = 1`` on: an
    estimate acts one step later), set the inputs from the bus and read the outputs;
``truth(k, values, out)``
    write the true ``w1 w2 ms mL T2 me`` of sample ``k`` into ``out`` (NaN where unknown);
``advance(k, t, Ts, values)``
    set again the inputs whose source is an FMU later in the order, then step every FMU
    from ``t`` to ``t + Ts`` (a recording has nothing to advance).

Every name was resolved when the stage was built (:mod:`cosim.run.fmu_binding`): the loop
sees slots and value references only.
"""

from __future__ import annotations

import math
from operator import le
from pathlib import Path

import numpy as np

from ..fmi import PlantError, Recording
from ..scenario import Document, Scenario
from ..scenario.complete import read_recording
from ..scenario.schema import DEFAULT_OUTPUT_LIMIT
from .bus import Bus, as_slice
from .fmu_binding import FmuBinding, bind_fmus

TRUTH = ("w1", "w2", "ms", "mL", "T2", "me")
ML, T2 = TRUTH.index("mL"), TRUTH.index("T2")


class PlantFailure(Exception):
    """An FMU failed at a sample; the run stops there and keeps what it recorded."""

    def __init__(self, sample: int, time: float, error: PlantError):
        self.sample, self.time = sample, time
        super().__init__(f"the plant failed at sample {sample} (t = {time:.6g} s): {error}")


class FmuStage:
    """The scenario's FMUs, stepped in order; tracks the plant's true T2."""

    measured = None  # FMUs give true values: the measured copies come from the noise alone

    def __init__(self, units: list[FmuBinding], truth_slots: list[int], mL_slot: int, true_T2: float, info: dict,
                 parallel: bool = False, bus: Bus | None = None):
        self.units = units
        self.next_event = [0] * len(units)  # per FMU, the first of its events not yet applied
        # per FMU, its inputs, outputs, refreshed and external inputs as ports: one FMI call
        # each per step on arrays prepared once (cosim.fmi.cosimulation.Port)
        self.ports = [tuple(unit.runtime.port(mapped.refs, what) if mapped else None for mapped, what in (
            (unit.inputs, "setting inputs"), (unit.outputs, "reading outputs"), (unit.refresh, "setting inputs"),
            (unit.external, "setting inputs"))) for unit in units]
        self.steppers = [unit.runtime.stepper() for unit in units]  # doStep with its call bound once
        self.parallel = parallel
        # the bus slot each TRUTH value is read from; -1 (the bus's NaN slot) where there is none
        sources = list(truth_slots)
        sources[ML] = mL_slot
        self.truth_sources = np.array(sources, dtype=int)
        self.true_T2 = true_T2
        self.info = info
        # every FMU output on the bus, and how large it may grow (limits): a diverged FMU stops
        # the run at the sample it diverged, not as a complete run of astronomic numbers
        watched = [(bus.slots[name], unit.spec.limits.get(name, DEFAULT_OUTPUT_LIMIT), f"{unit.name}.{m.source}", name)
                   for unit in units for name, m in unit.spec.outputs.items()] if bus is not None else []
        self.watch = as_slice([w[0] for w in watched])
        self.bounds = [float(w[1]) for w in watched]
        self.watched = [w[2:] for w in watched]

    def _check_outputs(self, k: int, t: float, values: np.ndarray) -> None:
        # Python floats: on a handful of outputs a third of what the numpy expression costs
        current = values[self.watch].tolist()
        if all(map(le, map(abs, current), self.bounds)):  # NaN compares False
            return
        i = next(i for i, (x, bound) in enumerate(zip(current, self.bounds)) if not abs(x) <= bound)
        variable, bus_name = self.watched[i]
        state = "not finite" if not math.isfinite(current[i]) else f"beyond its limit ±{self.bounds[i]:g}"
        raise PlantFailure(k, t, PlantError(f"{variable} (bus {bus_name}) = {current[i]:.6g} is {state}: the FMU "
                                            f"diverged (the limit is limits.{bus_name} of the FMU's spec)"))

    def publish(self, k: int, t: float, values: np.ndarray) -> None:
        """Events, connections and inputs of t_k to every FMU, and their outputs of t_k to the
        bus: unit by unit in the order (sequential), or every output first, read on the
        inputs of the previous step, then every input (parallel)."""
        try:
            if self.parallel:
                for unit, (_, outputs, _, external) in zip(self.units, self.ports):
                    if k == 0 and external:  # no previous step: the outputs of t_0 see its signals
                        external.write(unit.external.from_bus(values))
                    if outputs:
                        unit.outputs.to_bus(outputs.read(), values)
            for i, unit in enumerate(self.units):
                inputs, outputs, _, _ = self.ports[i]
                if unit.events:
                    self._apply_events(i, k, t)
                if unit.links and k > 0:
                    self._apply_links(unit, values)
                if inputs:
                    unit.inputs.into(values, inputs.values)
                    inputs.send()
                if outputs and not self.parallel:
                    unit.outputs.to_bus(outputs.read(), values)
        except PlantError as exc:
            raise PlantFailure(k, t, exc) from None
        self._check_outputs(k, t, values)

    def _apply_events(self, i: int, k: int, t: float) -> None:
        """The parameter events of FMU ``i`` due at sample ``k`` (they are in sample order)."""
        unit = self.units[i]
        while self.next_event[i] < len(unit.events) and unit.events[self.next_event[i]].sample <= k:
            event = unit.events[self.next_event[i]]
            unit.runtime.set(event.refs, event.values, f"event at t = {t:g} s")
            if event.true_T2 is not None:
                self.true_T2 = event.true_T2
            self.next_event[i] += 1

    def _apply_links(self, unit: FmuBinding, values: np.ndarray) -> None:
        """The connections into ``unit``: the estimates of the previous sample, scaled."""
        for link in unit.links:
            value = link.scale * values[link.slot] + link.offset
            unit.runtime.set([link.ref], [value], f"connection {link.label}")
            if link.true_T2 is not None:
                self.true_T2 = link.true_T2(value)

    def truth(self, k: int, values: np.ndarray, out: np.ndarray) -> None:
        out[:] = values[self.truth_sources]
        out[T2] = self.true_T2

    def truth_names(self) -> set[str]:
        """The truth's names this stage writes itself (the FMUs' outputs are on the bus)."""
        return {"T2"}

    def advance(self, k: int, t: float, Ts: float, values: np.ndarray) -> None:
        try:
            for unit, (_, _, refresh, _), step in zip(self.units, self.ports, self.steppers):
                if refresh:
                    unit.refresh.into(values, refresh.values)
                    refresh.send()
                step(t, Ts)
        except PlantError as exc:
            raise PlantFailure(k + 1, t + Ts, exc) from None

    def close(self) -> None:
        for unit in self.units:
            unit.runtime.close()
        self.units = []


class RecordingStage:
    """A recording in place of the FMUs: its rows are the truth and go to the bus.

    A recording with a ``w1_measured`` column writes it, each sample, into ``measured_slot``
    (set by the plan): the measured copy of ``w1`` the estimators see.
    """

    def __init__(self, recording: Recording, true_T2: float, info: dict):
        self.columns = [recording.columns.get(name) for name in TRUTH]
        self.measured = recording.columns.get("w1_measured")
        self.measured_slot = -1
        self.true_T2 = true_T2
        self.info = info

    def publish(self, k: int, t: float, values: np.ndarray) -> None:
        if self.measured is not None:
            values[self.measured_slot] = self.measured[k]

    def truth(self, k: int, values: np.ndarray, out: np.ndarray) -> None:
        for i, column in enumerate(self.columns):
            out[i] = column[k] if column is not None else (self.true_T2 if i == T2 else math.nan)

    def truth_names(self) -> set[str]:
        """The truth's names this recording writes: its columns, and T2."""
        return {name for name, column in zip(TRUTH, self.columns) if column is not None} | {"T2"}

    def advance(self, k: int, t: float, Ts: float, values: np.ndarray) -> None:
        pass

    def close(self) -> None:
        pass


# -- building the stages ---------------------------------------------------------------


def recording_stage(scenario: Scenario, document: Document, base: Path) -> RecordingStage:
    plant = scenario.plant
    path = base / plant.recording
    recording = read_recording(scenario, document)
    times = recording.columns["time"]
    N, Ts = scenario.samples, scenario.step
    if len(times) < 2:
        raise document.error(("plant", "recording"), f"expected at least two samples in {path.name}, it has {len(times)}")
    if len(times) < N:
        raise document.error(("duration",), f"expected at most {(len(times) - 1) * Ts:g} s, the length of the recording")
    problem = sample_time_problem(times[:N], Ts)
    if problem:
        raise document.error(("step",), problem)
    role = "w1_measured" if "w1_measured" in recording.columns else "w1"
    seen = recording.columns[role][:N]
    if scenario.estimators and seen.min() == seen.max():  # nothing to identify, and no noise to read R off
        column = plant.columns.get(role, role)
        raise document.error(("plant", "columns", role), f"the speed column {column!r} is {seen[0]:g} throughout the "
                             f"{N} samples: the drive did not move in this log, so nothing can be identified; check "
                             "that the column is the motor's speed")
    true_T2 = plant.T2 if plant.T2 is not None else (scenario.truth.T2 if isinstance(scenario.truth.T2, float) else math.nan)
    return RecordingStage(recording, true_T2, {"recording": str(path)})


def sample_time_problem(times: np.ndarray, Ts: float) -> str | None:
    """Why a recording's ``times`` are not a grid of ``step`` = ``Ts`` (None if they are).

    A step may differ from ``Ts`` by 10^-6 of it plus what the time column can resolve: two
    float64 readings near ``t`` each carry up to half an ulp of ``t`` (a logger's epoch time
    stamps, 10^9 s, resolve 1.2e-7 s). Rows are counted in the data, the first row 1.
    """
    steps = np.diff(times)
    resolution = float(np.spacing(np.abs(times).max()))
    if resolution > 0.01 * Ts:
        return (f"expected times that resolve the step: near {np.abs(times).max():.3g} s a float64 resolves only "
                f"{resolution:.2g} s; subtract the first time stamp in the log")
    off = np.flatnonzero(np.abs(steps - Ts) > 1e-6 * Ts + 2 * resolution)
    if not off.size:
        return None
    k = int(off[np.argmax(np.abs(steps[off] - Ts))])  # the worst step: from row k + 1 to row k + 2
    typical = float(np.median(steps))
    scatter = float(np.median(np.abs(steps - typical)))
    if 2 * off.size > len(steps) and abs(typical - Ts) > 3 * scatter:  # another grid, not a jitter
        return f"expected the recording's sample time, {typical:g} s"
    if off.size <= max(3, len(steps) // 1000) and 2 * off.size < len(steps):
        return (f"the recording's times are {Ts:g} s apart but for {off.size} step{'s' if off.size > 1 else ''}: a "
                f"gap of {steps[k]:g} s from row {k + 1} ({times[k]:g} s) to row {k + 2}; replay the part before "
                "or after it (a run needs one sample time)")
    spread = float(np.abs(steps[off] - Ts).max() / Ts)
    return (f"the recording's sample time jitters: {off.size} of {len(steps)} steps differ from {Ts:g} s, by up to "
            f"{100 * spread:.3g} % (from row {k + 1}, {times[k]:g} s); resample the log onto a fixed {Ts:g} s grid")


def fmu_stage(scenario: Scenario, document: Document, base: Path, bus: Bus, estimates: set[str]) -> FmuStage:
    """The scenario's FMUs bound (:func:`cosim.run.fmu_binding.bind_fmus`), as a stage."""
    plant = scenario.plant
    bound = bind_fmus(scenario, document, base, bus, estimates)
    order = [unit.name for unit in bound.units]
    info = {**_info(bound.plant, list(bound.units), order, scenario.coupling), "mechanics": bound.mechanics.values,
            "base": None if plant.base is None else {"speed": plant.base.speed, "torque": plant.base.torque}}
    return FmuStage(list(bound.units), [bus.slots.get(name, -1) for name in TRUTH], _mL_slot(scenario, document, bus),
                    bound.initial_T2, info, scenario.coupling == "parallel", bus)


def _mL_slot(scenario: Scenario, document: Document, bus: Bus) -> int:
    """Where the true load torque is read; a name given in the file must be on the bus."""
    name = scenario.truth.mL
    if not name:
        return -1
    if name not in bus:
        if "mL" in scenario.truth.model_fields_set:
            raise document.error(("truth", "mL"), f"expected a signal or an FMU output, got {name!r}; "
                                                  f"the bus has {bus.available()}")
        return -1  # the default 'load_torque' is not there: no true load torque
    return bus.slots[name]


def _info(plant_unit: FmuBinding, units: list[FmuBinding], order: list[str], coupling: str) -> dict:
    main = plant_unit.runtime
    return {
        "fmu": str(main.path),
        "guid": main.guid,
        "fmi_version": main.fmi_version,
        "interface": main.interface,
        "generation_tool": main.description.generationTool,
        "components": {u.name: {"fmu": str(u.runtime.path), "guid": u.runtime.guid, "interface": u.runtime.interface}
                       for u in units},
        "order": order,
        "coupling": coupling,
    }
