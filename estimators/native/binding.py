"""Checked access to the kernel: C structs from the estimators' settings, and buffers.

Every array handed to C goes through :func:`buffer`, which checks dtype, shape,
contiguity and writability first: a wrong array is a ``ValueError`` naming it, never
memory corruption. The state structs are pointed at arrays allocated from the one layout
declaration (:mod:`estimators.layout`) by :func:`state_struct`.
"""

from __future__ import annotations

import numpy as np

from ..config import FilterConfig
from ..layout import STRUCTS, Nested, allocate, leaves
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


def point(target, struct: str, arrays: dict, dims: dict) -> None:
    """Point the cffi struct ``target`` (a ``struct`` of :mod:`estimators.layout`) at
    ``arrays`` (by dotted path, as :func:`~estimators.layout.allocate` makes them), its
    dimension fields set from ``dims``."""
    for dim in STRUCTS[struct].dims:
        setattr(target, dim, int(dims[dim]))
    for field in STRUCTS[struct].fields:
        if isinstance(field, Nested):
            point(getattr(target, field.name), field.struct,
                  {k[len(field.name) + 1:]: v for k, v in arrays.items() if k.startswith(field.name + ".")}, dims)
    for path, _, shape in leaves(struct, dims):
        if "." not in path:
            setattr(target, path, buffer(path, arrays[path], shape))


def state_struct(struct: str, dims: dict, arrays: dict | None = None):
    """``(arrays, cffi struct)`` of ``struct`` for ``dims``: fresh arrays at their initial
    values (or the given ones, checked), and a ``struct *`` pointing at them."""
    arrays = allocate(struct, dims) if arrays is None else arrays
    target = ffi.new(f"{struct} *")
    point(target, struct, arrays, dims)
    return arrays, target


def filter_struct(config: FilterConfig):
    """The kernel's ``mnekf_filter`` for a :class:`FilterConfig`."""
    f = ffi.new("mnekf_filter *")
    f.states, f.joint, f.motor = config.states, int(config.joint), int(config.motor)
    f.T1, f.Tc, f.Ts, f.R = config.T1, config.Tc, config.Ts, config.R
    for i, value in enumerate(np.asarray(config.Q, dtype=float).reshape(-1)):
        f.Q[i] = value
    for i, value in enumerate(np.asarray(config.P0, dtype=float).reshape(-1)):
        f.P0[i] = value
    f.lo, f.hi = config.inv_T2_bounds
    f.psi_lo, f.psi_hi = config.psi_bounds
    f.eta_lo, f.eta_hi = config.inv_T1_bounds
    f.discretisation = DISCRETISATION_CODES[config.discretisation]
    f.substeps = int(config.substeps)
    f.delay, f.torque_lag, f.averaged = config.delay, config.torque_lag, int(config.speed == "averaged")
    opening = config.opening
    f.open_factor = 0.0 if opening is None else opening.factor
    f.open_informed = 0.0 if opening is None else opening.informed
    f.open_samples = 1 if opening is None else opening.samples(config.Ts)
    return f


def layer_struct(decay: float, gain: float, floor: float, posterior: bool, lost=None,
                 likelihood_decay: float | None = None):
    """The kernel's ``mnekf_layer`` (Eq. 11-13; ``lost`` a :class:`~estimators.mnekf.LostMembers`
    or None, ``likelihood_decay`` its ``exp(-Ts/window)``)."""
    layer = ffi.new("mnekf_layer *")
    layer.decay, layer.gain, layer.floor, layer.posterior = decay, gain, floor, int(posterior)
    if lost is not None:
        layer.hold, layer.likelihood_decay = 1, likelihood_decay
        layer.margin, layer.spread, layer.converged = lost.margin, lost.spread, lost.converged
    return layer


def detection_struct(detection, config: FilterConfig):
    """The kernel's ``mnekf_detection`` for a :class:`~estimators.ChangeDetection`."""
    counts = detection.samples(config.Ts)
    d = ffi.new("mnekf_detection *")
    d.threshold = detection.threshold
    d.armed_level = detection.armed_below * config.P0[4, 4]
    d.settled_within = detection.settled_within
    d.settled_check, d.settled_checks = counts["settled_check"], counts["settled_checks"]
    d.spacing, d.settle, d.confirm, d.repeats = (counts["spacing"], counts["settle"], counts["confirm"],
                                                 detection.repeats)
    d.reopen, d.reopen_within = detection.reopen, detection.reopen_within
    d.reopen_after, d.reopen_hold = counts["reopen_after"], counts["reopen_hold"]
    return d


def load_steps_struct(settings):
    """The kernel's ``mnekf_load_steps`` for a :class:`~estimators.LoadSteps`."""
    s = ffi.new("mnekf_load_steps *")
    for name in ("walk", "threshold", "armed_below", "fit_max", "window", "settle", "fit_window"):
        setattr(s, name, getattr(settings, name))
    return s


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


__all__ = ["REASONS", "Record", "buffer", "detection_struct", "filter_struct", "layer_struct", "lib", "ffi",
           "load_steps_struct", "point", "state_struct"]
