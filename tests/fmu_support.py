"""Plain fmpy helpers for the tests: an FMU2Slave whose log messages are kept."""

from __future__ import annotations

import ctypes
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.fmi.fmu_logging import callbacks2, forget


class LoggedFMU:
    """An extracted FMU from which instances with a capturing logger are made."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.description = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.directory = extract(str(path))
        self.messages: list[tuple[int, str]] = []

        # the process's one logger (a ctypes logger of our own would be fmpy's proxy target
        # after this object is gone: cosim.fmi.fmu_logging says why that crashes)
        self.callbacks = callbacks2(id(self), lambda status, text: self.messages.append((status, text)), proxy=True)

    def slave(self, name: str = "instance") -> FMU2Slave:
        slave = FMU2Slave(
            guid=self.description.guid,
            unzipDirectory=self.directory,
            modelIdentifier=self.description.coSimulation.modelIdentifier,
            instanceName=name,
        )
        slave.instantiate(callbacks=self.callbacks)
        return slave

    def close(self) -> None:
        forget(id(self))
        shutil.rmtree(self.directory, ignore_errors=True)


def run_drive(
    fmu: LoggedFMU,
    time: np.ndarray,
    inputs: dict[str, np.ndarray],
    outputs: list[str],
    parameters: dict[str, float] | None = None,
) -> np.ndarray:
    """Step ``fmu`` over ``time``: set the inputs at t_k, read the outputs at t_k, step."""
    slave = fmu.slave()
    try:
        for name, value in (parameters or {}).items():
            slave.setReal([fmu.vr[name]], [value])
        slave.setupExperiment(startTime=float(time[0]))
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        in_refs = [fmu.vr[n] for n in inputs]
        out_refs = [fmu.vr[n] for n in outputs]
        columns = list(inputs.values())
        result = np.empty((len(time), len(outputs)))
        for k, t in enumerate(time):
            slave.setReal(in_refs, [float(c[k]) for c in columns])
            result[k] = slave.getReal(out_refs)
            if k + 1 < len(time):
                slave.doStep(float(t), float(time[k + 1] - t))
        slave.terminate()
    finally:
        slave.freeInstance()
    return result


def temporary_copy(path: Path) -> Path:
    directory = Path(tempfile.mkdtemp())
    return Path(shutil.copy(path, directory / path.name))


def loaded_libraries() -> list[str]:
    """The name of every shared object loaded in this process, as it was given to ``dlopen``
    (glibc's ``dl_iterate_phdr``; ``dl_phdr_info`` begins with ``dlpi_addr``, ``dlpi_name``);
    empty where there is no such function (the double release is glibc's exit order)."""
    if not sys.platform.startswith("linux"):
        return []

    class Info(ctypes.Structure):
        _fields_ = [("addr", ctypes.c_void_p), ("name", ctypes.c_char_p)]

    names: list[str] = []

    def collect(info, size, data) -> int:
        names.append((info.contents.name or b"").decode(errors="replace"))
        return 0

    visit = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(Info), ctypes.c_size_t, ctypes.c_void_p)(collect)
    ctypes.CDLL(None).dl_iterate_phdr(visit, None)
    return [name for name in names if name]


def release_loaded_pythonfmu() -> None:
    """:func:`cosim.fmi.cosimulation.release_embedded_python` for every library loaded here."""
    from cosim.fmi.cosimulation import release_embedded_python

    for name in loaded_libraries():
        try:  # already loaded: RTLD_NOLOAD finds it by the name dlopen was given, file deleted or not
            library = ctypes.CDLL(name, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        except OSError:
            continue
        release_embedded_python(library)
