"""The pythonfmu slave of the system FMU: our master, stepped a sample at a time.

``SETTINGS`` (a subclass's, see :mod:`cosim.export.system_fmu`) names the scenario file in
the FMU's resources, the signals the host sets (inputs), the recorded columns published
as outputs and the scenario's step ``Ts``. Each ``do_step(t, h)`` runs ``h / Ts`` samples
of the master (the phases of :class:`~cosim.run.loop.SampleStepper`) with the inputs held;
the outputs after it are the row of the last sample run, ``t + h - Ts``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from .pythonfmu_support import element, entry


class SystemSlave(Fmi2Slave):
    """The scenario of ``SETTINGS`` as one Co-Simulation FMU."""

    SETTINGS: dict = {}
    description = "mnekf-cosim: a two-mass drive co-simulation with its estimators, as one FMU"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        s = self.SETTINGS
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=s["Ts"])
        self.inputs = {name: float(s["starts"][name]) for name in s["external"]}
        for name in s["external"]:
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                                        start=self.inputs[name], **entry(self.inputs, name)), nested=False)
        self.out = np.zeros(len(s["outputs"]))
        for j, name in enumerate(s["outputs"]):
            self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                        initial=Fmi2Initial.exact, getter=element(self.out, j)), nested=False)
        self.simulation = None

    def _error(self, message: str) -> None:
        self.log(message, status=Fmi2Status.error, category="logStatusError")

    def exit_initialization_mode(self):
        from cosim.run import Simulation
        from cosim.run.estimators import build_estimators
        from cosim.run.loop import SampleStepper
        from cosim.scenario import ScenarioError, load_scenario

        from cosim.fmi import fmu_logging

        fmu_logging.LOGGER_PROXY = False  # the host's logger must keep its own messages (see there)
        path = Path(self.resources) / self.SETTINGS["scenario"]
        try:
            scenario, document = load_scenario(path)
            self.estimators = build_estimators(scenario, document)
            self.simulation = Simulation(scenario, document, self.estimators, progress=False)
        except ScenarioError as exc:  # e.g. an inner FMU missing from the resources
            self._error(f"the system's scenario cannot be run: {exc}")
            raise ValueError(str(exc)) from None
        plan = self.simulation.plan
        self.Ts = scenario.step
        self.stepper = SampleStepper(plan)
        self.rng = np.random.default_rng(scenario.noise.seed)
        self.sources = [None if name in self.inputs else source for name, source in plan.signals.items()]
        self.signal_names = list(plan.signals)
        self.noise_std = plan.noise_std
        self.noisy = len(plan.noisy_slots)
        self.column = [plan.layout.columns.index(name) for name in self.SETTINGS["outputs"]]
        self.k = 0

    def do_step(self, current_time, step_size):
        from estimators import FilterDivergedError

        from cosim.run.plant import PlantFailure

        samples = int(round(step_size / self.Ts))
        if samples < 1 or abs(samples * self.Ts - step_size) > 1e-9 * self.Ts:
            self._error(f"communication step {step_size:g} s is not a multiple of the scenario's step {self.Ts:g} s")
            return False
        try:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                for _ in range(samples):
                    self._sample()
        except (PlantFailure, FilterDivergedError) as exc:
            self._error(str(exc))
            return False
        return True

    def _sample(self) -> None:
        k, Ts = self.k, self.Ts
        t = k * Ts
        values = np.array([self.inputs[name] if source is None else source.values(np.array([t]))[0]
                           for name, source in zip(self.signal_names, self.sources)])
        noise = self.rng.standard_normal((1, self.noisy))[0] * self.noise_std
        self.stepper.sample(k, t, values, noise)
        self.out[:] = self.stepper.row[self.column]
        self.stepper.advance(k, t, Ts)
        self.k += 1

    def terminate(self):
        if self.simulation is not None:
            from cosim.run.estimators import close_estimators

            self.simulation.close()
            close_estimators(self.estimators)
            self.simulation = None
