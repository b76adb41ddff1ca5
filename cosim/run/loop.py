"""The fixed-step co-simulation master: the loop over a :class:`~cosim.run.plan.Plan`.

Each sample ``k`` (time ``t_k = k Ts``) goes through the same phases:

1. **signals**: the sources write the references of ``t_k`` to the bus;
2. **plant**: each FMU, in the scenario's ``order`` (default: the plant, then the
   ``components``), applies its parameter events and the connections aimed at it, takes
   its inputs from the bus and writes its outputs to it (a recording writes its row);
3. **truth**: the true ``w1 w2 ms mL T2 me`` of ``t_k`` are recorded and put on the bus;
4. **noise**: seeded measurement noise is added to the copies of the signals the
   estimators see, never to the recorded truth;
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

import sys
import time as clock
from dataclasses import dataclass

import numpy as np

from estimators import FilterDivergedError

from ..scenario import Document, Scenario
from .plan import Plan, build_plan
from .plant import PlantFailure


@dataclass
class Stop:
    """Why a run ended before its last sample."""

    sample: int
    time: float
    message: str


class Simulation:
    """One scenario, ready to step: its plan built (FMUs opened, names resolved)."""

    def __init__(self, scenario: Scenario, document: Document, estimators: list, progress: bool | None = None):
        self.scenario = scenario
        self.progress = sys.stderr.isatty() if progress is None else progress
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
                return Stop(exc.sample, exc.time, f"estimator {exc}")
        return None

    def _execute(self, recorder, chunk: int) -> None:
        plan, N, Ts = self.plan, self.scenario.samples, self.scenario.step
        stage = plan.stage
        signal_columns, truth_columns, measured_columns = (plan.columns[g] for g in ("signals", "truth", "measured"))
        signal_slots, truth_slots = plan.signal_slots, plan.truth_slots
        noisy_slots, measured_slots = plan.noisy_slots, plan.measured_slots
        rng = np.random.default_rng(self.scenario.noise.seed)
        row = np.full(len(plan.layout.columns), np.nan)
        values = plan.new_values()
        # each estimator writes into its slice of this one row buffer, bound once
        estimators = [(b.estimator.row_writer(row[b.row]), row[b.row], b.u_slot, b.y_slot, b.fused)
                      for b in plan.estimators]
        progress = _Progress(self.scenario.name, N, self.progress)
        for c0 in range(0, N, chunk):
            times = np.arange(c0, min(c0 + chunk, N)) * Ts
            signal_values = np.array([source.values(times) for source in plan.signals.values()]).reshape(-1, len(times))
            noise = rng.standard_normal((len(times), len(plan.noisy_slots))) * plan.noise_std
            for j, t in enumerate(times):
                k = c0 + j
                row[0] = t
                row[signal_columns] = values[signal_slots] = signal_values[:, j]
                stage.publish(k, t, values)
                stage.truth(k, values, row[truth_columns])
                values[truth_slots] = row[truth_columns]
                row[measured_columns] = values[measured_slots] = values[noisy_slots] + noise[j]
                for write, out, u_slot, y_slot, fused in estimators:
                    write(values[u_slot], values[y_slot])
                    values[fused] = out[:5]
                recorder.append(row)
                if k + 1 < N:
                    stage.advance(k, t, Ts, values)
            progress.report(min(c0 + chunk, N))
        progress.finish()

    def close(self) -> None:
        self.plan.close()


class _Progress:
    """A one-line progress report on stderr, at most twice a second."""

    def __init__(self, name: str, total: int, enabled: bool):
        self.name, self.total, self.enabled = name, total, enabled
        self.started = self.last = clock.perf_counter()

    def report(self, done: int) -> None:
        if not self.enabled:
            return
        now = clock.perf_counter()
        if now - self.last > 0.5 or done >= self.total:
            self.last = now
            rate = done / max(now - self.started, 1e-9)
            sys.stderr.write(f"\r{self.name}: {done}/{self.total} samples, {100 * done / self.total:5.1f} %, "
                             f"{(self.total - done) / rate:6.1f} s left ")
            sys.stderr.flush()

    def finish(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
