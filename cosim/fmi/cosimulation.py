"""A Co-Simulation FMU stepped through fmpy.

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
from pathlib import Path

from . import fast_calls, fmu_logging
from .fmu_file import PlantError, probe_binary, read_description
from .fmu_logging import callbacks2, forget, instantiate2
from .variables import ACCESSORS, VariableTable, to_fmu


def _needed_to_run(name: str) -> bool:
    return not name.startswith(("sources/", "documentation/"))


def release_embedded_python(library) -> None:
    """Let an FMU built by PythonFMU drop its interpreter state now, not at process exit.

    PythonFMU's export library (up to 0.7 at least) keeps a static ``std::shared_ptr`` to
    its interpreter state and resets it again in an ``__attribute__((destructor))``
    function. Its C++ symbols make the library unloadable on glibc (``dlclose`` does
    nothing), so both run at process exit: the static's destructor first, then the reset
    of the destroyed pointer, which releases the freed block a second time. The process
    then aborts ("corrupted double-linked list", status -6) after a run that wrote all its
    results, depending on the heap's history. Calling the library's exported
    ``finalizePythonInterpreter`` while it is alive drops the global reference (the live
    instance keeps its own until ``fmi2FreeInstance``) and leaves nothing to release twice;
    the next instance of the same FMU creates the state anew. Other FMUs do not export it.
    """
    finalize = getattr(library, "finalizePythonInterpreter", None)  # ctypes: None if not exported
    if finalize is not None:
        finalize.restype = None
        finalize.argtypes = []
        finalize()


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
        # what runs: the binaries, the resources and the description, not the C sources
        self._directory = extract(str(self.path), include=_needed_to_run)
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
                self._environment = id(self)
                self._callbacks = callbacks2(self._environment, lambda status, text, log=self.log: log.append(text),
                                             proxy=fmu_logging.LOGGER_PROXY)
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

    def port(self, refs: list[int], what: str) -> "Port":
        """A fixed list of handles to set or read every step (:class:`Port`)."""
        plain = type(self) is FmuRuntime and refs and (not self._special or self._special.keys().isdisjoint(refs))
        return Port(self, refs, what) if plain else SlowPort(self, refs, what)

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

    def stepper(self):
        """:meth:`do_step` as a function ``(time, step)`` with what it calls bound once: for
        an FMI 2.0 Co-Simulation FMU, fmpy's own ``fmi2DoStep`` of the library on the
        instance, without fmpy's per-call wrapper and through a cffi pointer
        (:mod:`cosim.fmi.fast_calls`: the loop calls it every sample)."""
        if not (self.fmi_version.startswith("2") and type(self) is FmuRuntime):
            return self.do_step
        call = fast_calls.pointer(self._slave.dll.fmi2DoStep, "fmi2_do_step")
        component = fast_calls.instance(self._slave.component)

        def step_fmi2(time: float, step: float) -> None:
            status = call(component, time, step, 1)
            if status > 1:  # above fmi2Warning
                self._step_refused(time, status)

        return step_fmi2

    def _step_refused(self, time: float, status: int) -> None:
        from fmpy.fmi1 import FMICallException

        raise PlantError(f"doStep at t = {time:.6g} s failed "
                         f"({FMICallException(function='fmi2DoStep', status=status)})", self.log)

    def do_step(self, time: float, step: float) -> None:
        if self.fmi_version.startswith("2") and type(self) is FmuRuntime:
            # fmpy's own fmi2DoStep of the library, called without fmpy's per-call wrapper
            status = self._slave.dll.fmi2DoStep(self._slave.component, time, step, 1)
            if status > 1:  # above fmi2Warning
                self._step_refused(time, status)
            return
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
            release_embedded_python(self._slave.dll)
            try:
                self._slave.freeInstance()
            except Exception:
                pass
            self._slave = None
        forget(getattr(self, "_environment", None))
        shutil.rmtree(self._directory, ignore_errors=True)


class Port:
    """Real (FMI 3.0: Float64) variables of a Co-Simulation FMU, set or read with one FMI call
    and no allocation: the value references and a value buffer are built once (fmpy's
    ``setReal``/``getReal`` build both, and a Python list, on every call), and ``values`` is
    that buffer seen as a numpy array: fill it, then :meth:`send`; or :meth:`read` into it.
    The call is fmpy's own function of the FMU's library, through a cffi pointer
    (:mod:`cosim.fmi.fast_calls`); a refused call is a :class:`PlantError` quoting the FMU's
    log, as through the runtime's :meth:`~FmuRuntime.set` and :meth:`~FmuRuntime.get`.
    """

    def __init__(self, runtime: FmuRuntime, refs: list[int], what: str):
        self.runtime, self.what = runtime, what
        self._buffers = fast_calls.Values(refs)  # kept: the calls point into it
        self.values = self._buffers.array
        slave = runtime._slave
        fmi3 = runtime.fmi_version.startswith("3")
        self._names = ("fmi3SetFloat64", "fmi3GetFloat64") if fmi3 else ("fmi2SetReal", "fmi2GetReal")
        kind = "fmi3_values" if fmi3 else "fmi2_values"
        self._set, self._get = (fast_calls.pointer(getattr(slave.dll, name), kind) for name in self._names)
        # the arguments never change: the buffer is passed by address (FMI 3.0 adds nValues)
        b = self._buffers
        self._args = (fast_calls.instance(slave.component), b.refs, b.count, b.buffer) + ((b.count,) if fmi3 else ())

    def send(self) -> None:
        """Set the variables to :attr:`values`."""
        status = self._set(*self._args)
        if status > 1:  # above fmi2Warning / fmi3Warning
            self._refused(self._names[0], status, self.what)

    def write(self, values) -> None:
        """Set the variables to ``values`` (anything numpy takes as their number of floats)."""
        self.values[:] = values
        self.send()

    def read(self):
        """The variables' current values (the buffer: copy it to keep it past the next read)."""
        status = self._get(*self._args)
        if status > 1:
            self._refused(self._names[1], status, "reading outputs")
        return self.values

    def _refused(self, function: str, status: int, what: str) -> None:
        from fmpy.fmi1 import FMICallException

        raise PlantError(f"{what} failed ({FMICallException(function=function, status=status)})", self.runtime.log)


class SlowPort:
    """:class:`Port`'s interface over the runtime's own :meth:`FmuRuntime.set` and
    :meth:`FmuRuntime.get`: for variables of other types, arrays, and Model Exchange FMUs
    (whose ``set`` skips inputs that did not change)."""

    def __init__(self, runtime: FmuRuntime, refs: list[int], what: str):
        import numpy as np

        self.runtime, self.refs, self.what = runtime, list(refs), what
        self.values = np.zeros(len(self.refs))

    def send(self) -> None:
        self.runtime.set(self.refs, self.values, self.what)

    def write(self, values) -> None:
        self.runtime.set(self.refs, values, self.what)

    def read(self):
        return self.runtime.get(self.refs)
