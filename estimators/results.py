"""What an estimator reports: one sample (:class:`Estimate`) or a whole run (:class:`Trajectory`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .two_mass_model import INV_T2


class _MemberT2:
    @property
    def member_T2(self) -> np.ndarray:
        """Every member's load time constant, ``1/x[4]``."""
        return 1.0 / self.members[..., INV_T2]


@dataclass(frozen=True, eq=False)
class Estimate(_MemberT2):
    """The estimate after the measurement of one sample.

    x
        fused state ``[w1, w2, ms, mL, 1/T2]`` (for one filter, its state). For a
        multiple-model estimator the first four entries are Eq. (14), the weighted sum of
        the members' states, and the fifth is ``1/T2`` of the fused ``T2`` below, so
        that ``x[4] == 1/T2`` holds for every estimator (it is *not* the weighted sum of
        the members' ``1/T2``).
    T2
        fused load time constant (s). For a multiple-model estimator this is the weighted
        sum of the members' T2 (Eq. 14 applied to T2, not to 1/T2).
    members, P_diag
        every member filter's state and covariance diagonal, ``(n, 5)``.
    weights
        the members' weights, ``(n,)``, positive and summing to 1.
    scores
        what the weights are computed from: the MNEKF's accumulated absolute speed errors
        (Eq. 11), the MMAE's log-likelihoods, the IMM's mode probabilities; zeros for a
        single NEKF.
    innovations
        ``y - w1`` of each member before its update, ``(n,)``.
    """

    x: np.ndarray
    T2: float
    members: np.ndarray
    P_diag: np.ndarray
    weights: np.ndarray
    scores: np.ndarray
    innovations: np.ndarray


@dataclass(frozen=True, eq=False)
class Trajectory(_MemberT2):
    """The estimates of a whole replay, the sample axis first.

    Shapes for ``N`` samples, ``n`` members and, when the replay was batched over ``R``
    runs, an extra run axis after the sample axis: ``x`` ``(N[, R], 5)``, ``T2``
    ``(N[, R])``, ``members`` and ``P_diag`` ``(N[, R], n, 5)``, ``weights``, ``scores``
    and ``innovations`` ``(N[, R], n)``.
    """

    x: np.ndarray
    T2: np.ndarray
    members: np.ndarray
    P_diag: np.ndarray
    weights: np.ndarray
    scores: np.ndarray
    innovations: np.ndarray

    def __len__(self) -> int:
        return self.x.shape[0]
