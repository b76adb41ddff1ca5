"""What an estimator reports: one sample (:class:`Estimate`) or a whole run (:class:`Trajectory`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .two_mass_model import INV_T2


ESTIMATE_PARTS = ("x", "T2", "members", "P_diag", "weights", "scores", "innovations")  # of every Estimate


class _MemberT2:
    __slots__ = ()

    @property
    def member_T2(self) -> np.ndarray:
        """Every member's load time constant, ``1/x[4]``."""
        return 1.0 / self.members[..., INV_T2]


def block_size(n: int, states: int = 5) -> int:
    """Values of one sample's estimate of ``n`` members of ``states`` states in one block
    (see :func:`split_block`)."""
    return states + 1 + (2 * states + 3) * n


def split_block(block: np.ndarray, n: int, states: int = 5) -> tuple:
    """The parts of an estimate kept in one block: ``x`` (s), ``T2`` (1), ``members`` and
    ``P_diag`` (n x s each), ``weights``, ``scores`` and ``innovations`` (n each), for
    ``s = states``."""
    s = states
    m = s + 1  # where the members start
    return (block[0:s], float(block[s]), block[m:m + s * n].reshape(n, s), block[m + s * n:m + 2 * s * n].reshape(n, s),
            block[m + 2 * s * n:m + (2 * s + 1) * n], block[m + (2 * s + 1) * n:m + (2 * s + 2) * n],
            block[m + (2 * s + 2) * n:m + (2 * s + 3) * n])


class Estimate(_MemberT2):
    """The estimate after the measurement of one sample.

    Attributes
    ----------
    x
        fused state ``[w1, w2, ms, mL, 1/T2]`` (for one filter, its state; with the shaft
        identified a sixth entry, psi of the fused T2 and Tc). For a
        multiple-model estimator the first four entries are Eq. (14), the weighted sum of
        the members' states, and the fifth is ``1/T2`` of the fused ``T2`` below, so
        that ``x[4] == 1/T2`` holds for every estimator (it is *not* the weighted sum of
        the members' ``1/T2``).
    T2
        fused load time constant (s). For a multiple-model estimator this is the weighted
        sum of the members' T2 (Eq. 14 applied to T2, not to 1/T2).
    members
        every member filter's state, ``(n, 5)`` (``(n, 6)`` with the shaft identified).
    P_diag
        every member filter's covariance diagonal, of the shape of ``members``.
    weights
        the members' weights, ``(n,)``, positive and summing to 1.
    scores
        what the weights are computed from: the MNEKF's accumulated absolute speed errors
        (Eq. 11), the MMAE's log-likelihoods, the IMM's mode probabilities; zeros for a
        single NEKF.
    innovations
        ``y - w1`` of each member before its update, ``(n,)``.

    The native kernel hands its estimate over as one block (:meth:`from_block`), split
    into these parts only when one is read: building an estimate costs next to nothing.
    """

    __slots__ = ("_parts", "_block", "_layout")

    def __init__(self, x, T2, members, P_diag, weights, scores, innovations):
        self._parts = (x, T2, members, P_diag, weights, scores, innovations)

    @classmethod
    def from_block(cls, block: np.ndarray, n: int, states: int = 5) -> "Estimate":
        return estimates_from_blocks(n, states)(block)

    def _part(self, index: int):
        try:
            return self._parts[index]
        except AttributeError:  # made from a block: split at the first read
            self._parts = split_block(self._block, *self._layout)
            return self._parts[index]

    x = property(lambda self: self._part(0))
    T2 = property(lambda self: self._part(1))
    members = property(lambda self: self._part(2))
    P_diag = property(lambda self: self._part(3))
    weights = property(lambda self: self._part(4))
    scores = property(lambda self: self._part(5))
    innovations = property(lambda self: self._part(6))


def estimates_from_blocks(n: int, states: int = 5):
    """A function ``block -> Estimate`` for blocks of ``n`` members of ``states`` states
    (:func:`split_block`), the block kept as it is: what the native online step calls every
    sample, so it only makes the object and sets two fields."""
    layout, new = (n, states), object.__new__

    def estimate(block: np.ndarray) -> Estimate:
        made = new(Estimate)
        made._block, made._layout = block, layout
        return made

    return estimate


@dataclass(frozen=True, eq=False)
class Trajectory(_MemberT2):
    """The estimates of a whole replay, the sample axis first.

    Shapes for ``N`` samples, ``n`` members and, when the replay was batched over ``R``
    runs, an extra run axis after the sample axis: ``x`` ``(N[, R], s)``, ``T2``
    ``(N[, R])``, ``members`` and ``P_diag`` ``(N[, R], n, s)``, ``weights``, ``scores``
    and ``innovations`` ``(N[, R], n)``, for ``s`` = 5 states (6 with the shaft identified);
    ``changes`` ``(N[, R])`` with change detection (:mod:`estimators.changes`), else None:
    at a sample that detected a change the samples since its onset + 1, ``STOPPED`` (-1)
    where the detection stopped, ``REOPENED`` (-2) where a small change re-opened the
    covariance of 1/T2, elsewhere 0.
    """

    x: np.ndarray
    T2: np.ndarray
    members: np.ndarray
    P_diag: np.ndarray
    weights: np.ndarray
    scores: np.ndarray
    innovations: np.ndarray
    changes: np.ndarray | None = None

    def __len__(self) -> int:
        return self.x.shape[0]
