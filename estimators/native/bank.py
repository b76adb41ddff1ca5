"""The bank of NEKFs on the kernel: :class:`~estimators.bank.FilterBank`'s interface, its
arithmetic in C (used by the MMAE and the IMM, whose second layers, and whose GLR tests, stay
numpy)."""

from __future__ import annotations

import numpy as np

from ..bank import FilterBank
from ..errors import FilterDivergedError
from .binding import REASONS, buffer, ffi, filter_struct, lib, state_struct


class NativeFilterBank(FilterBank):
    """A :class:`FilterBank` whose update, prediction, check and reset run in C.

    ``x`` and ``P`` stay numpy arrays the caller may read and replace (the IMM mixes
    them); they are handed to C afresh on every call, and every update and prediction writes
    fresh arrays of its innovations, gains and Jacobians, as the numpy bank does.
    """

    def __init__(self, config, initial_states, names=None):
        super().__init__(config, initial_states, names)
        self._struct = filter_struct(config)
        self._reason = ffi.new("int *")
        self._arrays, self._bank = state_struct("mnekf_bank", {"filters": self.n, "states": config.states})
        self._arrays["x0"][:] = self.initial_states
        self.age, self.walk = self._arrays["age"], self._arrays["walk"]  # the kernel advances them in place
        self.E = None if config.opening is None else self._arrays["E"]

    def _point(self, **fresh) -> None:
        """Hand the current ``x`` and ``P`` (and the ``fresh`` output arrays) to the struct."""
        self.x = np.ascontiguousarray(self.x, dtype=float)
        self.P = np.ascontiguousarray(self.P, dtype=float)
        for name, array in {"x": self.x, "P": self.P, **fresh}.items():
            setattr(self._bank, name, buffer(name, array, array.shape))

    def update(self, y) -> None:
        s = self.config.states
        y = np.ascontiguousarray(np.broadcast_to(np.asarray(y, dtype=float), (self.n,)))
        self.innovation, self.innovation_variance, self.K = np.empty(self.n), np.empty(self.n), np.empty((self.n, s))
        self._point(innovation=self.innovation, S=self.innovation_variance, K=self.K)
        lib.mnekf_bank_update(self._struct, self._bank, buffer("y", y, (self.n,), writable=False))

    def predict(self, u, q_load=None) -> None:
        s = self.config.states
        u = np.ascontiguousarray(np.broadcast_to(np.asarray(u, dtype=float), (self.n,)))
        self.F = np.empty((self.n, s, s))
        self._point(F=self.F)
        walk = ffi.NULL if q_load is None else buffer("q_load", np.ascontiguousarray(q_load, dtype=float), (self.n,),
                                                      writable=False)
        lib.mnekf_bank_predict(self._struct, self._bank, buffer("u", u, (self.n,), writable=False), walk)

    def reset(self, indices) -> None:
        self._point()
        mask = np.zeros(self.n, dtype=np.uint8)
        mask[np.asarray(indices, dtype=int)] = 1
        lib.mnekf_bank_reset(self._struct, self._bank, ffi.cast("unsigned char *", ffi.from_buffer(mask)))

    def check(self, sample: int) -> None:
        self._point()
        failed = lib.mnekf_bank_check(self._struct, self._bank, self._reason)
        if failed >= 0:
            raise FilterDivergedError(self.names[failed], sample, sample * self.config.Ts, REASONS[self._reason[0]])
