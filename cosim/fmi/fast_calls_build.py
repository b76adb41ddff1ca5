"""The cffi declarations of :mod:`cosim.fmi.fast_calls`, prepared at ``pip install``
(``cffi_modules`` in ``setup.py``; cffi's ABI out-of-line mode: a Python module
``cosim.fmi._fmi_calls`` with the types already parsed, no C compiler involved), so that
stepping an FMU does not import a C parser. Without it :mod:`~cosim.fmi.fast_calls` parses
the same declarations when first imported."""

from __future__ import annotations

from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent

# The FMI functions the loop calls, by the types of the FMI 2.0 and 3.0 headers: fmi2Status
# and fmi3Status are C enums (ints), value references unsigned ints, Real/Float64 doubles.
DECLARATIONS = """
typedef int (*fmi2_values)(void *instance, const unsigned int vr[], size_t nvr, double value[]);
typedef int (*fmi3_values)(void *instance, const unsigned int vr[], size_t nvr, double value[], size_t nValues);
typedef int (*fmi2_do_step)(void *instance, double currentCommunicationPoint, double communicationStepSize,
                            int noSetFMUStatePriorToCurrentPoint);
"""

ffibuilder = FFI()
ffibuilder.cdef(DECLARATIONS)
ffibuilder.set_source("cosim.fmi._fmi_calls", None)

if __name__ == "__main__":  # in place, for development: python cosim/fmi/fast_calls_build.py
    ffibuilder.compile(tmpdir=str(HERE.parents[1]), verbose=True)
