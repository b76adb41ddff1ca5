"""An FMU stepped through fmpy.

:class:`FmuRuntime` is the one small adapter between the master and fmpy: it opens an
FMI 2.0 or 3.0 Co-Simulation FMU, resolves every variable name to its value reference
once, keeps the FMU's log messages, and turns a failed FMI call into a
:class:`PlantError` that quotes them.
"""

from __future__ import annotations

import shutil
from ctypes import byref
from dataclasses import dataclass
from pathlib import Path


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
        if self.log:
            text += "; FMU log: " + " | ".join(self.log[-5:])
        super().__init__(text)


@dataclass(frozen=True)
class FmuVariable:
    name: str
    vr: int
    causality: str
    variability: str
    start: float | None


_PROBED: dict[tuple, str | None] = {}


def probe_binary(path: Path, directory: Path, description) -> None:
    """Load the FMU's binary in a child process first: a broken one (truncated, built for
    another system) can crash the loading process with SIGBUS, so ours must not be the
    first to try. Once per FMU file (name, size, time) and process."""
    import subprocess
    import sys

    import fmpy

    identifier = description.coSimulation.modelIdentifier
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
            _PROBED[key] = f"{path.name}: its binary {binary.name} cannot be loaded ({why})"
    if _PROBED[key]:
        raise PlantError(_PROBED[key])


class FmuRuntime:
    """An instantiated, initialised co-simulation FMU with name-resolved access."""

    def __init__(self, path: Path, instance_name: str = "plant"):
        from fmpy import extract, read_model_description

        self.path = Path(path)
        try:
            self.description = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises plain exceptions for broken archives
            raise PlantError(f"{self.path}: not a readable FMU ({exc})") from None
        if self.description.coSimulation is None:
            raise PlantError(f"{self.path}: the FMU does not support Co-Simulation")
        self.fmi_version = self.description.fmiVersion
        self.guid = self.description.guid
        self.variables: dict[str, FmuVariable] = {}
        for v in self.description.modelVariables:
            if v.type in ("Real", "Float64"):
                start = float(v.start) if v.start not in (None, "") else None
                self.variables[v.name] = FmuVariable(v.name, v.valueReference, v.causality, v.variability, start)
        self.log: list[str] = []
        self.instance_name = instance_name
        self._directory = extract(str(self.path))
        self._slave = None
        try:
            probe_binary(self.path, Path(self._directory), self.description)
            self._open()
        except BaseException:  # nothing of a failed FMU stays behind
            shutil.rmtree(self._directory, ignore_errors=True)
            raise

    # -- set-up ----------------------------------------------------------------

    def _open(self) -> None:
        identifier = self.description.coSimulation.modelIdentifier
        common = dict(guid=self.guid, unzipDirectory=self._directory, modelIdentifier=identifier,
                      instanceName=self.instance_name)
        try:
            if self.fmi_version.startswith("3"):
                from fmpy.fmi3 import FMU3Slave

                self._slave = FMU3Slave(**common)

                def log3(environment, status, category, message):
                    self.log.append(message.decode("utf-8", "replace"))

                self._slave.instantiate(logMessage=log3)
                self._get, self._set = self._slave.getFloat64, self._slave.setFloat64
            else:
                from fmpy import calloc, free
                from fmpy.fmi2 import (
                    FMU2Slave,
                    fmi2CallbackAllocateMemoryTYPE,
                    fmi2CallbackFreeMemoryTYPE,
                    fmi2CallbackFunctions,
                )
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
                self._slave = FMU2Slave(**common)
                self._slave.instantiate(callbacks=self._callbacks)
                self._get, self._set = self._slave.getReal, self._slave.setReal
        except PlantError:
            raise
        except Exception as exc:
            raise PlantError(f"{self.path}: cannot be instantiated ({exc})", self.log) from None

    def references(self, names, role: str) -> list[int]:
        """Value references of ``names``; a name the FMU lacks is a PlantError naming it."""
        refs = []
        for name in names:
            if name not in self.variables:
                raise PlantError(f"{self.path.name} has no real variable '{name}' ({role})")
            refs.append(self.variables[name].vr)
        return refs

    def initialise(self, parameters: dict[str, float], start: dict[str, float], start_time: float = 0.0) -> None:
        values = {**start, **parameters}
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
            self._set(refs, [float(v) for v in values])
        except Exception as exc:
            raise PlantError(f"{what} failed ({exc})", self.log) from None

    def get(self, refs: list[int]) -> list[float]:
        try:
            return self._get(refs)
        except Exception as exc:
            raise PlantError(f"reading outputs failed ({exc})", self.log) from None

    def do_step(self, time: float, step: float) -> None:
        try:
            self._slave.doStep(time, step)
        except Exception as exc:
            raise PlantError(f"doStep at t = {time:.6g} s failed ({exc})", self.log) from None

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
