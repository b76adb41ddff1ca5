"""An FMU stepped through fmpy.

:class:`FmuRuntime` is the one small adapter between the master and fmpy: it opens an
FMI 2.0 or 3.0 Co-Simulation FMU, resolves every variable name to a handle once, keeps the
FMU's log messages, and turns a failed FMI call into a :class:`PlantError` that quotes them.

What the bus (one float array) can carry, every variable of a numeric type: FMI 2.0 Real,
Integer, Boolean, Enumeration; FMI 3.0 Float64, Float32, Int8 ... UInt64, Boolean,
Enumeration. Integers are rounded to the nearest one when set, Booleans are 1.0 and 0.0 (set:
true for any non-zero value). An FMI 3.0 array variable is addressed element by element,
1-based and row-major like Modelica: ``y[2]``, ``A[1,3]``; its size follows the structural
parameters (set in configuration mode before initialisation, :meth:`FmuRuntime.configure`).
Strings, Binary and Clocks are not carried.

Stepping an FMI 3.0 FMU: it is instantiated without event mode and without early return
(FMI 3.0, 4.2: the FMU then handles its events inside ``fmi3DoStep``); an FMU that still
returns early, or asks to terminate, stops the run with a :class:`PlantError` saying when.
"""

from __future__ import annotations

import math
import shutil
from ctypes import byref
from dataclasses import dataclass
from pathlib import Path

from .variables import ACCESSORS, VariableTable, to_fmu


# fmpy's logger proxy formats an FMU's variadic log messages in C, but it keeps one Python
# target per process. Every FmuRuntime therefore registers the same target, _dispatch, and
# tells its instances apart by the component environment it passes to the FMU (its own
# number), so each FMU's messages reach its own log however many are open. Inside another
# tool's process (the system FMU) registering it would take the host's messages, so the
# system FMU turns it off; our own FMUs' messages need no formatting.
LOGGER_PROXY = True
_LOGS: dict[int, list] = {}  # environment number -> the log of that FmuRuntime
_DISPATCH = None


def _dispatcher():
    """The one ctypes logger of the process (kept alive here), dispatching by environment."""
    global _DISPATCH
    if _DISPATCH is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def dispatch(environment, name, status, category, message):
            log = _LOGS.get(environment or 0)
            if log is not None:
                log.append(message.decode("utf-8", "replace"))

        _DISPATCH = fmi2CallbackLoggerTYPE(dispatch)
    return _DISPATCH


class PlantError(Exception):
    """The plant failed or refused a call; ``log`` holds the FMU's last messages."""

    def __init__(self, message: str, log: list[str] | None = None):
        self.log = list(log or [])
        text = message
        if self.log:  # one line: an FMU's message may span several (a Python traceback)
            text += "; FMU log: " + " | ".join(" ".join(m.split()) for m in self.log[-5:])
        super().__init__(text)


class InterfaceError(PlantError):
    """The FMU has not the interface asked for (``interface:``)."""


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


_PROBED: dict[tuple, str | None] = {}


def probe_binary(path: Path, directory: Path, description, identifier: str) -> None:
    """Load the FMU's binary in a child process first: a broken one (truncated, built for
    another system) can crash the loading process with SIGBUS, so ours must not be the
    first to try. Once per FMU file (name, size, time) and process."""
    import subprocess
    import sys

    import fmpy

    folder = fmpy.platform_tuple if description.fmiVersion.startswith("3") else fmpy.platform
    binary = directory / "binaries" / folder / (identifier + fmpy.sharedLibraryExtension)
    if not binary.exists():
        raise PlantError(f"{path.name}: no binary for this platform (expected binaries/{folder}/{binary.name})")
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key not in _PROBED:
        completed = subprocess.run([sys.executable, "-S", "-c", "import ctypes, sys; ctypes.CDLL(sys.argv[1])",
                                    str(binary)], capture_output=True, text=True, timeout=60)
        if completed.returncode == 0:
            _PROBED[key] = None
        else:
            lines = completed.stderr.strip().splitlines()
            why = (f"the loader crashed with signal {-completed.returncode}" if completed.returncode < 0
                   else lines[-1] if lines else f"exit status {completed.returncode}")
            # the FMU's own path of the binary, not the temporary folder it was unpacked into
            why = why.replace(str(binary), f"binaries/{folder}/{binary.name}")
            _PROBED[key] = f"{path.name}: its binary {binary.name} cannot be loaded ({why})"
    if _PROBED[key]:
        raise PlantError(_PROBED[key])


def read_description(path: Path):
    from fmpy import read_model_description

    try:
        return read_model_description(str(path))
    except Exception as exc:  # fmpy raises plain exceptions for broken archives
        raise PlantError(f"{path}: not a readable FMU ({exc})") from None


def instantiate2(fmu, callbacks) -> None:
    """``fmi2Instantiate`` with logging off (an FMU may log every call with it on); when the
    FMU refuses, once more with logging on, so that it says why (a PythonFMU's import
    error, a license check) and its messages reach the error."""
    try:
        fmu.instantiate(callbacks=callbacks)
    except Exception:
        fmu.instantiate(callbacks=callbacks, loggingOn=True)


def open_fmu(path: Path, instance_name: str = "plant", interface: str = "auto", solver=None) -> "FmuRuntime":
    """The FMU at ``path`` as a runtime: its Co-Simulation interface, or its Model Exchange
    interface integrated by fmpy's solvers (:class:`ModelExchangeRuntime`). ``auto`` takes
    Co-Simulation where the FMU has it, else Model Exchange."""
    path = Path(path)
    description = read_description(path)
    problem = interface_problem(description, interface, path.name)
    if problem:
        raise InterfaceError(problem)
    if chosen_interface(description, interface) == "model-exchange":
        return ModelExchangeRuntime(path, instance_name, solver or SolverSettings(), description)
    return FmuRuntime(path, instance_name, description)


def chosen_interface(description, interface: str) -> str:
    """``interface`` with ``auto`` made Co-Simulation where the FMU has it, else Model Exchange."""
    if interface != "auto":
        return interface
    return "co-simulation" if description.coSimulation is not None else "model-exchange"


def interface_problem(description, interface: str, file_name: str) -> str | None:
    """Why the FMU cannot be opened through ``interface`` (None when it can); the one sentence
    of both ``cosim check`` and ``cosim run``."""
    has = {"co-simulation": description.coSimulation is not None, "model-exchange": description.modelExchange is not None}
    wanted = chosen_interface(description, interface)
    if has[wanted]:
        return None
    others = [name for name, present in has.items() if present]
    return (f"{file_name} has no {wanted} interface; it has {', '.join(others) or 'none'}"
            + (" (interface: auto takes what there is)" if others else ""))


class FmuRuntime:
    """An instantiated, initialised co-simulation FMU with name-resolved access."""

    interface = "co-simulation"

    def __init__(self, path: Path, instance_name: str = "plant", description=None):
        from fmpy import extract

        self.path = Path(path)
        self.description = description or read_description(self.path)
        if self.description.coSimulation is None and self.interface == "co-simulation":
            raise PlantError(f"{self.path}: the FMU does not support Co-Simulation")
        self.fmi_version = self.description.fmiVersion
        self.guid = self.description.guid
        self.structural: dict[str, float] = {}  # structural parameters as configured
        self._tabulate()  # variables, arrays, unmapped: see VariableTable
        self.log: list[str] = []
        self.instance_name = instance_name
        self._directory = extract(str(self.path))
        self._slave = None
        try:
            probe_binary(self.path, Path(self._directory), self.description, self.identifier)
            self._open()
        except BaseException:  # nothing of a failed FMU stays behind
            shutil.rmtree(self._directory, ignore_errors=True)
            raise

    # -- variables ---------------------------------------------------------------

    def _tabulate(self) -> None:
        """Every variable the bus can carry, array elements by the current structural parameters."""
        table = VariableTable(self.description, self.structural, self.path.name)
        self.table = table
        self.variables, self.arrays, self.unmapped = table.variables, table.arrays, table.unmapped
        self._special, self._array_values = table.special, table.array_values
        self._group_cache: dict[tuple, dict] = {}  # handles change with the table

    def describe(self, name: str) -> str:
        """Why ``name`` is not a variable the bus can carry, and what there is instead."""
        return self.table.describe(name)

    def configure(self, parameters: dict[str, float]) -> None:
        """Set the structural parameters among ``parameters`` (FMI 3.0 configuration mode,
        before initialisation); the array variables take the sizes they give."""
        structural = {n: v for n, v in parameters.items()
                      if n in self.variables and self.variables[n].causality == "structuralParameter"}
        if not structural:
            return
        try:
            self._slave.enterConfigurationMode()
            self.set(self.references(structural, "structural parameter"), list(structural.values()),
                     "setting structural parameters")
            self._slave.exitConfigurationMode()
        except PlantError:
            raise
        except Exception as exc:
            raise PlantError(f"configuring {self.path.name} failed ({exc})", self.log) from None
        self.structural.update(structural)
        self._tabulate()

    # -- set-up ----------------------------------------------------------------

    @property
    def identifier(self) -> str:
        return self.description.coSimulation.modelIdentifier

    def _open(self) -> None:
        common = dict(guid=self.guid, unzipDirectory=self._directory, modelIdentifier=self.identifier,
                      instanceName=self.instance_name)
        try:
            if self.fmi_version.startswith("3"):
                def log3(environment, status, category, message):
                    self.log.append(message.decode("utf-8", "replace"))

                self._slave = self._instance3(common, log3)
                self._get, self._set = self._slave.getFloat64, self._slave.setFloat64
            else:
                from fmpy import calloc, free
                from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions
                from fmpy.logging import addLoggerProxy

                self._environment = id(self)
                _LOGS[self._environment] = self.log
                self._callbacks = fmi2CallbackFunctions()
                self._callbacks.logger = _dispatcher()
                self._callbacks.componentEnvironment = self._environment
                self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                if LOGGER_PROXY:
                    addLoggerProxy(byref(self._callbacks))
                self._slave = self._instance2(common)
                self._get, self._set = self._slave.getReal, self._slave.setReal
        except PlantError:
            raise
        except Exception as exc:
            raise PlantError(f"{self.path}: cannot be instantiated ({exc})", self.log) from None

    def _instance3(self, common: dict, log):
        from fmpy.fmi3 import FMU3Slave

        slave = FMU3Slave(**common)
        # no event mode, no early return: the FMU handles its events inside doStep
        slave.instantiate(logMessage=log, eventModeUsed=False, earlyReturnAllowed=False)
        return slave

    def _instance2(self, common: dict):
        from fmpy.fmi2 import FMU2Slave

        slave = FMU2Slave(**common)
        instantiate2(slave, self._callbacks)
        return slave

    def references(self, names, role: str) -> list[int]:
        """Handles of ``names`` for :meth:`get` and :meth:`set`; a name the FMU lacks is a
        PlantError naming it and what there is."""
        refs = []
        for name in names:
            if name not in self.variables:
                raise PlantError(f"{self.describe(name)} ({role})")
            refs.append(self.variables[name].handle)
        return refs

    def initialise(self, parameters: dict[str, float], start: dict[str, float], start_time: float = 0.0) -> None:
        values = {n: v for n, v in {**start, **parameters}.items() if n not in self.structural}
        if values:
            self.set(self.references(values, "parameter or start value"), list(values.values()), "setting parameters")
        try:
            if self.fmi_version.startswith("3"):
                self._slave.enterInitializationMode(startTime=start_time)
            else:
                self._slave.setupExperiment(startTime=start_time)
                self._slave.enterInitializationMode()
            self._slave.exitInitializationMode()
        except Exception as exc:
            raise PlantError(f"initialisation of {self.path.name} failed ({exc})", self.log) from None

    # -- stepping ---------------------------------------------------------------

    def set(self, refs: list[int], values, what: str = "setting inputs") -> None:
        try:
            if not self._special or self._special.keys().isdisjoint(refs):
                self._set(refs, [float(v) for v in values])
            else:
                self._set_mixed(refs, values)
        except Exception as exc:
            raise PlantError(f"{what} failed ({exc})", self.log) from None

    def get(self, refs: list[int]) -> list[float]:
        try:
            if not self._special or self._special.keys().isdisjoint(refs):
                return self._get(refs)
            return self._get_mixed(refs)
        except Exception as exc:
            raise PlantError(f"reading outputs failed ({exc})", self.log) from None

    def _accessor(self, kind: str, verb: str):
        return getattr(self._slave, verb + ACCESSORS[self.fmi_version[0]][kind])

    def _groups(self, refs) -> dict[tuple[str, int, int], list[tuple[int, int | None]]]:
        """(type, value reference, size) -> [(position in refs, element)]: one FMI call each;
        worked out once per list of handles (a run sets and reads the same lists every step)."""
        key = tuple(refs)
        cached = self._group_cache.get(key)
        if cached is not None:
            return cached
        groups: dict[tuple[str, int, int], list] = {}
        for position, handle in enumerate(refs):
            variable = self._special.get(handle)
            if variable is None:
                groups.setdefault(("Float64" if self.fmi_version.startswith("3") else "Real", handle, 1), []).append(
                    (position, None))
            else:
                groups.setdefault((variable.type, variable.vr, variable.size), []).append((position, variable.element))
        self._group_cache[key] = groups
        return groups

    def _get_mixed(self, refs) -> list[float]:
        out = [0.0] * len(refs)
        for (kind, vr, size), places in self._groups(refs).items():
            values = self._accessor(kind, "get")([vr], size) if size > 1 else self._accessor(kind, "get")([vr])
            for position, element in places:
                out[position] = float(values[element or 0])
        return out

    def _set_mixed(self, refs, values) -> None:
        values = list(values)
        for (kind, vr, size), places in self._groups(refs).items():
            if size > 1:  # an array is set whole: the elements not given keep their last values
                whole = self._array_values[vr]
                for position, element in places:
                    whole[element] = float(values[position])
                if any(math.isnan(v) for v in whole):
                    name = next(v.name for v in self.variables.values() if v.vr == vr).split("[")[0]
                    raise PlantError(f"{self.path.name}: set every element of {name} (its start values do not fit "
                                     f"its configured size {size})")
                self._accessor(kind, "set")([vr], [to_fmu(kind, v) for v in whole])
            else:
                self._accessor(kind, "set")([vr], [to_fmu(kind, values[places[-1][0]])])

    def do_step(self, time: float, step: float) -> None:
        try:
            returned = self._slave.doStep(time, step)
        except Exception as exc:
            raise PlantError(f"doStep at t = {time:.6g} s failed ({exc})", self.log) from None
        if self.fmi_version.startswith("3"):  # eventEncountered, terminateSimulation, earlyReturn, lastSuccessfulTime
            _, terminate, early, last = returned
            if terminate:
                raise PlantError(f"{self.path.name} asked to end the simulation in the step from t = {time:.6g} s "
                                 f"(fmi3DoStep: terminateSimulation, last successful time {last:.6g} s)", self.log)
            if early:
                raise PlantError(f"{self.path.name} returned early from the step at t = {time:.6g} s, at "
                                 f"{last:.6g} s, though instantiated without early return", self.log)

    def close(self) -> None:
        if self._slave is not None:
            try:
                self._slave.terminate()
            except Exception:
                pass  # an FMU in its error state may refuse; freeing it is still right
            try:
                self._slave.freeInstance()
            except Exception:
                pass
            self._slave = None
        _LOGS.pop(getattr(self, "_environment", None), None)
        shutil.rmtree(self._directory, ignore_errors=True)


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
            self._time = start_time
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
