"""The native core: the NEKF bank and the MNEKF's second layer in C (``kernel.c``).

The C source is the one implementation of the compiled estimator: this package binds it
with cffi (built at ``pip install``), and the estimator FMU compiles the same file. The
numpy code elsewhere in :mod:`estimators` is the readable reference and the fallback.

:func:`resolve_backend` turns an estimator's ``backend`` argument into the one it uses:
``"native"`` (the kernel, an error if it is not built), ``"numpy"``, or ``"auto"``
(native when built, otherwise numpy with one :class:`NativeUnavailableWarning`).
"""

from __future__ import annotations

import warnings

from ..errors import EstimatorConfigError

try:
    from ._kernel import ffi, lib
except ImportError as exc:  # not built (no C compiler at install time) or hidden
    ffi = lib = None
    UNAVAILABLE = f"the native kernel estimators.native._kernel is not built ({exc})"
else:
    UNAVAILABLE = None

BACKENDS = ("auto", "native", "numpy")


class NativeUnavailableWarning(UserWarning):
    """``backend="auto"`` fell back to numpy: results are the reference's, steps are slower."""


_warned = False


def available() -> bool:
    return lib is not None


def resolve_backend(backend: str) -> str:
    """``"native"`` or ``"numpy"`` for ``backend`` in ``auto | native | numpy``."""
    global _warned
    if backend not in BACKENDS:
        raise EstimatorConfigError("backend", "'auto', 'native' or 'numpy'", backend)
    if backend == "numpy":
        return "numpy"
    if lib is not None:
        return "native"
    if backend == "native":
        raise EstimatorConfigError("backend", f"'auto' or 'numpy': {UNAVAILABLE}; reinstall with a C compiler "
                                              "(pip install -e .)", backend)
    if not _warned:
        _warned = True
        warnings.warn(f"{UNAVAILABLE}; the estimators use numpy (same results, slower)", NativeUnavailableWarning,
                      stacklevel=3)
    return "numpy"
