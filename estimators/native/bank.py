"""The bank of NEKFs on the kernel: :class:`~estimators.bank.FilterBank`'s interface,
its arithmetic in C (used by the MMAE and the IMM, whose second layers stay numpy)."""

from __future__ import annotations

import numpy as np

from ..bank import FilterBank
from ..errors import FilterDivergedError
from .binding import REASONS, buffer, ffi, filter_struct, lib, loads_for, loads_pointer


class NativeFilterBank(FilterBank):
    """A :class:`FilterBank` whose update, prediction, check and reset run in C.

    ``x`` and ``P`` stay numpy arrays the caller may read and replace (the IMM mixes
    them); they are handed to C afresh on every call.
    """

    def __init__(self, config, initial_states, names=None):
        super().__init__(config, initial_states, names)
        self._struct = filter_struct(config)
        self._reason = ffi.new("int *")
        self.load_steps = loads_for(config, self.n)  # the kernel's, in place of the numpy test
        self._loads = loads_pointer(self.load_steps)

    def _buffers(self):
        self.x = np.ascontiguousarray(self.x, dtype=float)
        self.P = np.ascontiguousarray(self.P, dtype=float)
        s = self.config.states
        return buffer("x", self.x, (self.n, s)), buffer("P", self.P, (self.n, s, s))

    def update(self, y) -> None:
        x, P = self._buffers()
        y = np.ascontiguousarray(np.broadcast_to(np.asarray(y, dtype=float), (self.n,)))
        # fresh arrays, as the numpy bank has: a caller may keep the previous ones
        self.innovation, self.innovation_variance = np.empty(self.n), np.empty(self.n)
        lib.mnekf_bank_update(self._struct, self.n, x, P, buffer("y", y, (self.n,), writable=False),
                              buffer("innovation", self.innovation, (self.n,)),
                              buffer("S", self.innovation_variance, (self.n,)), self._loads)

    def predict(self, u) -> None:
        x, P = self._buffers()
        u = np.ascontiguousarray(np.broadcast_to(np.asarray(u, dtype=float), (self.n,)))
        lib.mnekf_bank_predict(self._struct, self.n, x, P, buffer("u", u, (self.n,), writable=False), self._loads)

    def reset(self, indices) -> None:
        x, P = self._buffers()
        mask = np.zeros(self.n, dtype=np.uint8)
        mask[np.asarray(indices, dtype=int)] = 1
        x0 = np.ascontiguousarray(self.initial_states)
        lib.mnekf_bank_reset(self._struct, self.n, x, P, buffer("x0", x0, x0.shape, writable=False),
                             ffi.cast("unsigned char *", ffi.from_buffer(mask)), self._loads)

    def check(self, sample: int) -> None:
        x, P = self._buffers()
        failed = lib.mnekf_bank_check(self._struct, self.n, x, P, self._reason)
        if failed >= 0:
            raise FilterDivergedError(self.names[failed], sample, sample * self.config.Ts, REASONS[self._reason[0]])


class NativeSingle:
    """One NEKF's update, prediction and check in C, in place on its ``x (s,)`` and ``P (s, s)``."""

    def __init__(self, config):
        self._struct = filter_struct(config)
        self._config = config
        self._s = config.states
        self._reason = ffi.new("int *")
        self._value = np.zeros(1)
        self._innovation = np.zeros(1)
        self._S = np.zeros(1)
        self._p_value = buffer("value", self._value, (1,))
        self._p_innovation = buffer("innovation", self._innovation, (1,))
        self._p_S = buffer("S", self._S, (1,))

    def load_steps(self):
        """A fresh load-step test of the filter in C (None without one): ``loads`` below."""
        return loads_for(self._config, 1)

    def update(self, x: np.ndarray, P: np.ndarray, y: float, loads=None) -> float:
        self._value[0] = y
        s = self._s
        lib.mnekf_bank_update(self._struct, 1, buffer("x", x, (s,)), buffer("P", P, (s, s)), self._p_value,
                              self._p_innovation, self._p_S, loads_pointer(loads))
        return float(self._innovation[0])

    @property
    def innovation_variance(self) -> float:
        """``S = C P C^T + R`` of the last update."""
        return float(self._S[0])

    def predict(self, x: np.ndarray, P: np.ndarray, u: float, loads=None) -> None:
        self._value[0] = u
        s = self._s
        lib.mnekf_bank_predict(self._struct, 1, buffer("x", x, (s,)), buffer("P", P, (s, s)), self._p_value,
                               loads_pointer(loads))

    def check(self, x: np.ndarray, P: np.ndarray) -> str | None:
        """Why the filter diverged, or None."""
        s = self._s
        failed = lib.mnekf_bank_check(self._struct, 1, buffer("x", x, (s,), writable=False),
                                      buffer("P", P, (s, s), writable=False), self._reason)
        return REASONS[self._reason[0]] if failed >= 0 else None
