"""The fixed-step co-simulation master: the loop over a :class:`~cosim.run.plan.Plan`.

Each sample ``k`` (time ``t_k = k Ts``) goes through the same phases:

1. **signals**: the sources write the references of ``t_k`` to the bus;
2. **plant**: each FMU, in the scenario's ``order`` (default: the plant, then the
   ``components``), applies its parameter events and the connections aimed at it, takes
   its inputs from the bus and writes its outputs to it (a recording writes its row);
3. **truth**: the true ``w1 w2 ms mL T2 me`` of ``t_k`` are recorded and put on the bus;
4. **noise and sensors**: seeded measurement noise is added to the copies of the signals the
   estimators see, never to the recorded truth, and the scenario's sensors make their copies
   (an encoder's count, a delay: :mod:`cosim.run.sensors`);
5. **estimators**: every estimator steps with its ``u`` and ``y`` of ``t_k``, writes its
   columns into the row and its fused estimate to the bus;
6. **record** the row of ``t_k``;
7. **advance**: every FMU sets again those inputs whose source is an FMU later in the
   order (their values of ``t_k`` are known only now) and steps to ``t_k+1``.

So an FMU output reaches an estimator, and any FMU, in the same step: with the order
[plant, controller] the plant's states at t_k go to the controller, and the controller's
torque of t_k drives the plant over [t_k, t_k+1] (a sampled controller, as on a digital
drive). An FMU output that depends directly on an input of the same step must come
from an FMU earlier in the order. An estimate reaches an FMU (``connections``) one step
later: it acts on [t_k+1, t_k+2].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators import FilterDivergedError

from ..progress import Progress
from ..scenario import Document, Scenario
from .bus import as_slice
from .plan import Plan, build_plan
from .plant import PlantFailure


@dataclass
class Stop:
    """Why a run ended before its last sample."""

    sample: int
    time: float
    message: str
    interrupted: bool = False  # by the user (Ctrl-C, SIGTERM), not by the run itself
    diverged: str | None = None  # the label of the filter that diverged (``MNEKF.NEKF1``), if one did


class Simulation:
    """One scenario, ready to step: its plan built (FMUs opened, names resolved)."""

    def __init__(self, scenario: Scenario, document: Document, estimators: list, progress: bool | None = None):
        self.scenario = scenario
        self.progress = progress  # see cosim.progress: None is a bar on a terminal, lines elsewhere
        self.plan: Plan = build_plan(scenario, document, estimators)
        self.layout = self.plan.layout
        self.plant_info = self.plan.plant_info

    def execute(self, recorder, chunk: int = 4096) -> Stop | None:
        """Step all samples, appending rows to ``recorder``; returns why it stopped early.

        numpy's floating-point warnings are silenced: a diverging estimator is reported
        once, by its own check, with the filter and the sample.
        """
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            try:
                self._execute(recorder, chunk)
            except PlantFailure as failure:
                return Stop(failure.sample, failure.time, str(failure))
            except FilterDivergedError as exc:
                return Stop(exc.sample, exc.time, f"estimator {exc}", diverged=exc.filter)
        return None

    def _execute(self, recorder, chunk: int) -> None:
        plan, N, Ts = self.plan, self.scenario.samples, self.scenario.step
        rng = np.random.default_rng(self.scenario.noise.seed)
        stepper = SampleStepper(plan)
        progress = Progress(N, self.scenario.name, self.progress, unit="samples", announce=False)
        for c0 in range(0, N, chunk):
            times = np.arange(c0, min(c0 + chunk, N)) * Ts
            signal_values = np.array([source.values(times) for source in plan.signals.values()]).reshape(-1, len(times))
            noise = rng.standard_normal((len(times), len(plan.noisy_slots))) * plan.noise_std
            for j, t in enumerate(times):
                k = c0 + j
                stepper.sample(k, t, signal_values[:, j], noise[j])
                recorder.append(stepper.row)
                if k + 1 < N:
                    stepper.advance(k, t, Ts)
            progress.update_to(min(c0 + chunk, N))
        progress.close()

    def close(self) -> None:
        self.plan.close()


class SampleStepper:
    """The phases of one sample over a plan (see the module docstring), on one row buffer.

    :meth:`sample` runs phases 1-5 for sample ``k`` with the signals' values and the
    measurement noise of that sample and leaves the sample's row in :attr:`row`;
    :meth:`advance` steps the FMUs to the next sample. The loop above drives it over a whole
    run; the system FMU (:mod:`cosim.export.system_fmu`) drives it a sample at a time.
    """

    def __init__(self, plan: Plan):
        self.plan = plan
        self.stage = plan.stage
        self.columns = tuple(plan.columns[g] for g in ("signals", "truth", "outputs", "measured"))
        self.own_outputs = len(plan.output_slots) > 0  # most runs record none: skip the copy
        self.row = np.full(len(plan.layout.columns), np.nan)
        self.values = plan.new_values()
        # the bus's slots as slices where they are consecutive (most are): cheaper copies
        self.slots = tuple(as_slice(s) for s in (plan.signal_slots, plan.truth_slots, plan.output_slots,
                                                  plan.measured_slots, plan.noisy_slots))
        self.truth_row = self.row[self.columns[1]]  # a view: the stage writes the truth into the row
        self.sensors = plan.sensors
        measured = range(self.columns[3].start, self.columns[3].stop)
        self.sensor_columns, self.sensor_slots, self.true_slots = (
            list(measured), plan.measured_slots.tolist(), plan.noisy_slots.tolist())
        # each estimator writes into its slice of this one row buffer, bound once
        self.estimators = [(b.estimator.row_writer(self.row[b.row]), self.row[b.row], b.u_slot, b.y_slot, b.fused)
                           for b in plan.estimators]

    def sample(self, k: int, t: float, signal_values: np.ndarray, noise: np.ndarray) -> None:
        row, values, truth = self.row, self.values, self.truth_row
        signal_columns, _, output_columns, measured_columns = self.columns
        signal_slots, truth_slots, output_slots, measured_slots, noisy_slots = self.slots
        row[0] = t
        row[signal_columns] = values[signal_slots] = signal_values
        self.stage.publish(k, t, values)
        self.stage.truth(k, values, truth)
        values[truth_slots] = truth
        if self.own_outputs:
            row[output_columns] = values[output_slots]
        row[measured_columns] = values[measured_slots] = values[noisy_slots] + noise
        for j, sensor in self.sensors:  # a sensor makes its copy itself: the noise is one of its parts
            row[self.sensor_columns[j]] = values[self.sensor_slots[j]] = sensor.measure(
                values[self.true_slots[j]], values, noise[j])
        for write, out, u_slot, y_slot, fused in self.estimators:
            write(values[u_slot], values[y_slot])
            values[fused] = out[:5]

    def advance(self, k: int, t: float, Ts: float) -> None:
        self.stage.advance(k, t, Ts, self.values)
