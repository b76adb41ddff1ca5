"""Checked access to the kernel: C structs from the estimators' settings, and buffers.

Every array handed to C goes through :func:`buffer`, which checks dtype, shape,
contiguity and writability first: a wrong array is a ``ValueError`` naming it, never
memory corruption.
"""

from __future__ import annotations

import numpy as np

from ..config import FilterConfig
from ..results import block_size
from . import ffi, lib

DISCRETISATION_CODES = {"euler": 0, "substeps": 1, "zoh": 2}
REASONS = {1: "state or covariance is not finite", 2: "covariance P is no longer positive definite"}


def buffer(name: str, array: np.ndarray, shape: tuple, writable: bool = True):
    """A ``double *`` to ``array``, which must be float64, C-contiguous, of ``shape``."""
    if not isinstance(array, np.ndarray) or array.dtype != np.float64:
        raise ValueError(f"{name}: expected a float64 numpy array, got {getattr(array, 'dtype', type(array))}")
    if array.shape != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {array.shape}")
    if not array.flags.c_contiguous or (writable and not array.flags.writeable):
        raise ValueError(f"{name}: expected a C-contiguous{' writable' if writable else ''} array")
    # the caller keeps ``array`` alive as long as C may use the pointer
    return ffi.from_buffer("double[]", array, require_writable=writable)


def filter_struct(config: FilterConfig):
    """The kernel's ``mnekf_filter`` for a :class:`FilterConfig`."""
    f = ffi.new("mnekf_filter *")
    f.states = config.states
    f.T1, f.Tc, f.Ts, f.R = config.T1, config.Tc, config.Ts, config.R
    for i, value in enumerate(np.asarray(config.Q, dtype=float).reshape(-1)):
        f.Q[i] = value
    for i, value in enumerate(np.asarray(config.P0, dtype=float).reshape(-1)):
        f.P0[i] = value
    f.lo, f.hi = config.inv_T2_bounds
    f.psi_lo, f.psi_hi = config.psi_bounds
    f.discretisation = DISCRETISATION_CODES[config.discretisation]
    f.substeps = int(config.substeps)
    return f


def layer_struct(decay: float, gain: float, floor: float, posterior: bool):
    """The kernel's ``mnekf_layer`` (Eq. 11-13)."""
    layer = ffi.new("mnekf_layer *")
    layer.decay, layer.gain, layer.floor, layer.posterior = decay, gain, floor, int(posterior)
    return layer


class Loads:
    """The kernel's load-step test (``mnekf_load_steps``, ``mnekf_loads``) for ``m`` filters of
    ``s`` states, on buffers owned here (:class:`estimators.load_steps.LoadStepTest`'s layout)."""

    def __init__(self, settings, m: int, states: int):
        W, Wn = settings.window, settings.fit_window
        self.settings = ffi.new("mnekf_load_steps *")
        for name in ("walk", "threshold", "armed_below", "fit_max", "window", "settle", "fit_window"):
            setattr(self.settings, name, getattr(settings, name))
        self.arrays = {"D": np.zeros((m, W, states)), "a": np.zeros((m, W)), "J": np.zeros((m, W)),
                       "onset": np.full((m, W), -1.0), "fitted": np.zeros((m, W)), "nis": np.zeros((m, Wn)),
                       "total": np.zeros(m), "seen": np.zeros(m), "armed": np.zeros(m), "found": np.zeros(m)}
        self.struct = ffi.new("mnekf_loads *")
        self.struct.settings = self.settings
        self.struct.found_at = -1
        for name, array in self.arrays.items():
            setattr(self.struct, name, buffer(name, array, array.shape))

    @property
    def found(self) -> np.ndarray:
        """The filters that found a load step at the last update."""
        return self.arrays["found"] != 0.0

    @property
    def armed(self) -> np.ndarray:
        """The filters whose test is armed."""
        return self.arrays["armed"] != 0.0

    @property
    def fitted(self) -> np.ndarray:
        """(m, window): whether each filter fitted the data before each hypothesis' onset."""
        return self.arrays["fitted"] != 0.0


def loads_for(config: FilterConfig, m: int) -> Loads | None:
    """The kernel's load-step test for ``m`` filters of ``config`` (None: the load's random walk)."""
    return None if config.load_steps is None else Loads(config.load_steps, m, config.states)


def loads_pointer(loads: Loads | None):
    return ffi.NULL if loads is None else loads.struct


class Record:
    """The buffers of one sample's estimates for ``runs x n`` members of ``s`` states, and
    their ``mnekf_record``.

    ``block`` holds, per run: x (s), T2 (1), members (s n), P_diag (s n), weights (n),
    scores (n), innovations (n) -- in separate arrays when ``arrays`` are given (a
    replay's trajectories), else in one block (an online step).
    """

    def __init__(self, runs: int, n: int, states: int, arrays: dict | None = None):
        s = states
        shapes = {"x": (runs, s), "T2": (runs,), "members": (runs, n, s), "P_diag": (runs, n, s),
                  "weights": (runs, n), "scores": (runs, n), "innovations": (runs, n)}
        if arrays is None:
            self.block = np.zeros(block_size(n, s))
            arrays, start = {}, 0
            for name, shape in shapes.items():
                size = int(np.prod(shape))
                arrays[name] = self.block[start:start + size].reshape(shape)
                start += size
        self.arrays = arrays
        self.struct = ffi.new("mnekf_record *")
        for name, shape in shapes.items():
            target = arrays[name]  # (runs, ...) for one sample, (N, runs, ...) for a replay
            if target.shape[target.ndim - len(shape):] != shape:
                raise ValueError(f"{name}: expected shape (..., {', '.join(map(str, shape))}), got {target.shape}")
            setattr(self.struct, name, buffer(name, target, target.shape))


__all__ = ["REASONS", "Loads", "Record", "buffer", "filter_struct", "layer_struct", "lib", "ffi", "loads_for",
           "loads_pointer"]
