"""The FMI functions the master calls every sample, through cffi function pointers.

fmpy loads an FMU's library with ctypes and declares the argument types of each function;
ctypes then converts every argument on every call. For the calls of the loop (set and get
Real/Float64 values, ``fmi2DoStep``) that conversion costs more than setting the values:
a ``fmi2SetReal`` of two values through fmpy's ctypes function, its arguments prepared once,
takes about twice as long as the same function through a cffi pointer (0.62 against 0.32 µs,
``python tests/benchmarks/bench_fmu_step.py``; 2.1 µs through fmpy's ``setReal``).
These are the functions fmpy resolved, at their addresses in the library fmpy loaded: fmpy
stays the loader, only the call is cheaper. Every function returns the FMI status (an int:
0 OK, 1 Warning, above that a refusal).
"""

from __future__ import annotations

import ctypes

import numpy as np

try:
    from ._fmi_calls import ffi  # the declarations prepared at install (fast_calls_build.py)
except ImportError:  # a source tree never installed: parse them now
    from cffi import FFI

    from .fast_calls_build import DECLARATIONS

    ffi = FFI()
    ffi.cdef(DECLARATIONS)


def pointer(function, kind: str):
    """The ctypes ``function`` of a loaded library as a cffi pointer of type ``kind``
    (``fmi2_values``, ``fmi3_values`` or ``fmi2_do_step``)."""
    return ffi.cast(kind, ctypes.cast(function, ctypes.c_void_p).value)


def instance(component: int):
    """An FMU instance as fmpy keeps it (the address its instantiate function returned) for cffi."""
    return ffi.cast("void *", component)


class Values:
    """Value references and a buffer of as many doubles, allocated once: ``refs`` and
    ``buffer`` go to the calls, ``array`` is the buffer seen by numpy."""

    def __init__(self, refs: list[int]):
        self.count = len(refs)
        self.refs = ffi.new("unsigned int[]", [int(r) for r in refs])
        self.buffer = ffi.new("double[]", self.count)
        self.array = np.frombuffer(ffi.buffer(self.buffer), dtype=np.float64)
