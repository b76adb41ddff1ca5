"""A Model Exchange FMU behind the runtime interface of a Co-Simulation one: fmpy's
solvers integrate it between communication points, its events handled as
``fmpy.simulate_fmu`` handles them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .cosimulation import FmuRuntime
from .fmu_file import PlantError
from .fmu_logging import instantiate2


@dataclass(frozen=True)
class SolverSettings:
    """How a Model Exchange FMU is integrated between communication points: fmpy's
    ``cvode`` (SUNDIALS CVODE, BDF with variable step; fmpy's defaults: relative tolerance
    1e-5, a largest step of a fiftieth of the run) or ``euler`` (forward Euler at ``step``)."""

    method: str = "cvode"
    relative_tolerance: float = 1e-5
    max_step: float | None = None  # s; None: a fiftieth of the run, as fmpy.simulate_fmu
    step: float | None = None  # s, the fixed step of euler
    duration: float = 1.0  # s, the run's length (for max_step's default)


class _HeldInputs:
    """fmpy's solvers ask an input object for its values between communication points; the
    master holds every input over its step, so there is nothing to apply and no input event."""

    def apply(self, time, continuous=True, discrete=True, after_event=False):
        pass

    def nextEvent(self, time):  # noqa: N802 (fmpy's name)
        return math.inf


class ModelExchangeRuntime(FmuRuntime):
    """A Model Exchange FMU behind the interface of :class:`FmuRuntime`: ``do_step(t, h)``
    integrates it from t to t + h with fmpy's solver, the inputs held, handling its time
    events (``nextEventTime``), state events (event indicators, CVODE's root finding) and
    step events (``completedIntegratorStep``) as fmpy.simulate_fmu does. After inputs that
    changed, the solver restarts at t (the held inputs jump there); a discrete input is set
    in event mode."""

    interface = "model-exchange"

    def __init__(self, path: Path, instance_name: str, solver: SolverSettings, description=None):
        self.solver_settings = solver
        self._solver = None
        self._restart = False
        super().__init__(path, instance_name, description)

    @property
    def identifier(self) -> str:
        return self.description.modelExchange.modelIdentifier

    def _instance3(self, common: dict, log):
        from fmpy.fmi3 import FMU3Model

        model = FMU3Model(**common)
        model.instantiate(logMessage=log)
        return model

    def _instance2(self, common: dict):
        from fmpy.fmi2 import FMU2Model

        model = FMU2Model(**common)
        instantiate2(model, self._callbacks)
        return model

    def initialise(self, parameters, start, start_time: float = 0.0) -> None:
        super().initialise(parameters, start, start_time)
        fmu = self._slave
        try:
            self._event_iteration()
            fmu.enterContinuousTimeMode()
            self._solver = self._new_solver(start_time)
        except PlantError:
            raise
        except Exception as exc:
            raise PlantError(f"initialisation of {self.path.name} failed ({exc})", self.log) from None

    def _event_iteration(self) -> None:
        """Update the discrete states until they settle; remember the next time event."""
        fmu = self._slave
        update = fmu.updateDiscreteStates if self.fmi_version.startswith("3") else fmu.newDiscreteStates
        needed, terminate = True, False
        while needed and not terminate:
            needed, terminate, _, _, defined, next_time = update()
        if terminate:
            raise PlantError(f"{self.path.name} asked to end the simulation at an event", self.log)
        self._next_event = next_time if defined else math.inf

    def _new_solver(self, time: float):
        fmu, settings, md = self._slave, self.solver_settings, self.description
        fmi3 = self.fmi_version.startswith("3")
        common = dict(nx=md.numberOfContinuousStates, nz=md.numberOfEventIndicators, get_x=fmu.getContinuousStates,
                      set_x=fmu.setContinuousStates,
                      get_dx=fmu.getContinuousStateDerivatives if fmi3 else fmu.getDerivatives,
                      get_z=fmu.getEventIndicators, input=_HeldInputs())
        if settings.method == "euler":
            from fmpy.simulation import ForwardEuler

            return ForwardEuler(**common)
        from fmpy.sundials import CVodeSolver

        max_step = settings.max_step if settings.max_step is not None else settings.duration / 50.0
        return CVodeSolver(get_nominals=fmu.getNominalsOfContinuousStates, set_time=fmu.setTime, startTime=time,
                           maxStep=max_step, relativeTolerance=settings.relative_tolerance, **common)

    def _tabulate(self) -> None:
        super()._tabulate()
        self._discrete = {v.handle for v in self.variables.values() if v.variability == "discrete"}
        self._last: dict[int, float] = {}

    def set(self, refs, values, what: str = "setting inputs") -> None:
        """Set inputs between communication points, once the solver runs.

        The master sets every input at every sample, but an integrator must be restarted
        only where the right-hand side really changed: a CVODE reset throws away its step
        size and history, so restarting on every sample would make each 5 ms step start
        from scratch (slower, and a different trajectory than fmpy.simulate_fmu's). So values
        equal to the last ones set are skipped here; a changed one marks a restart at the
        next ``do_step`` (the held input jumps at its start). A discrete input can change
        only in event mode (FMI 2.0 section 3.2.2): it is set there, followed by an event
        iteration, before the solver goes on.
        """
        values = [float(v) for v in values]
        if self._solver is not None:
            changed = any(self._last.get(r) != v for r, v in zip(refs, values))
            self._last.update(zip(refs, values))
            if not changed:
                return
            self._restart = True
        if self._solver is not None and not self._discrete.isdisjoint(refs):  # discrete: in event mode only
            try:
                self._slave.enterEventMode()
                super().set(refs, values, what)
                self._event_iteration()
                self._slave.enterContinuousTimeMode()
            except PlantError:
                raise
            except Exception as exc:
                raise PlantError(f"{what} failed ({exc})", self.log) from None
        else:
            super().set(refs, values, what)

    def do_step(self, time: float, step: float) -> None:
        fmu, end = self._slave, time + step
        try:
            if self._restart:
                self._solver.reset(time)
                self._restart = False
            t = time
            while t < end and not math.isclose(t, end, rel_tol=1e-12, abs_tol=1e-12):
                target = min(end, self._next_event)
                if self.solver_settings.method == "euler":
                    target = min(target, t + self.solver_settings.step)
                state_event, _, t = self._solver.step(t, target)
                fmu.setTime(t)
                time_event = math.isclose(t, self._next_event, rel_tol=1e-12, abs_tol=1e-12)
                step_event = False
                if self.description.modelExchange.needsCompletedIntegratorStep:
                    step_event, terminate = fmu.completedIntegratorStep()
                    if terminate:
                        raise PlantError(f"{self.path.name} asked to end the simulation at t = {t:.6g} s", self.log)
                if state_event or time_event or step_event:
                    fmu.enterEventMode()
                    self._event_iteration()
                    fmu.enterContinuousTimeMode()
                    self._solver.reset(t)
        except PlantError:
            raise
        except Exception as exc:
            raise PlantError(f"integrating {self.path.name} from t = {time:.6g} s failed ({exc})", self.log) from None

    def close(self) -> None:
        self._solver = None
        super().close()
