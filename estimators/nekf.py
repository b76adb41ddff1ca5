"""The classical nonlinear extended Kalman filter, NEKF (paper Section 3, Eq. 4-10).

State ``x = [w1, w2, ms, mL, 1/T2]``, input ``u = me``, measurement ``y = w1`` (Eq. 4);
``C = [1, 0, 0, 0, 0]``. Per sample ``k``:

1. update with ``y(k)``: ``S = C P C^T + R``, ``K = P C^T S^-1``,
   ``x(k|k) = x(k|k-1) + K (y - C x(k|k-1))``,
   ``P(k|k) = (I - K C) P (I - K C)^T + K R K^T`` (Joseph form);
2. prediction with ``u(k)``: ``x(k+1|k) = f_d(x(k|k), u(k))`` and, with the Jacobian
   ``F_E(k)`` of Eq. (8)-(9) at ``x(k|k)``, ``P(k+1|k) = F_E P(k|k) F_E^T + Q`` (Eq. 10).

``1/T2`` is clipped into ``config.inv_T2_bounds`` after each of the two. With the shaft
identified (``config.identify == ("T2", "Tc")``) the state has a sixth entry, psi (see
:mod:`estimators.two_mass_model`), clipped into ``config.psi_bounds``, and ``C`` a sixth 0.

An NEKF is the bank of one (:class:`~estimators.bank.FilterBank`, whose docstring has the
arithmetic) with weight 1: the one sequence of :mod:`estimators.base` steps it, and with
``backend="native"`` the kernel's, so that change detection and the load-step test are the
same as an MNEKF's, the filter their only member. It is checked against FilterPy's
``ExtendedKalmanFilter`` (``tests/test_nekf_vs_filterpy.py``).
"""

from __future__ import annotations

import numpy as np

from .base import MultipleModelEstimator, RunState
from .changes import ChangeDetection
from .config import FilterConfig
from .errors import EstimatorConfigError


class NEKF(MultipleModelEstimator):
    """One NEKF started at ``initial_T2`` (s); with the shaft identified, at ``initial_Tc``
    (s; None: ``config.Tc``); ``changes`` a :class:`~estimators.changes.ChangeDetection`, or
    None (the default) for no detection.

    Its estimate is the filter's own: ``members`` holds its state, ``weights`` is 1 and
    ``scores`` 0; it publishes no member columns.
    """

    kind = "NEKF"
    # the second layer of a bank of one, in the kernel's terms (mnekf_layer): no score kept,
    # weight 1/(0 + 1) normalised to 1
    LAYER = {"decay": 0.0, "gain": 0.0, "floor": 1.0, "posterior": True}

    def __init__(self, config: FilterConfig, initial_T2: float | None = None, *, name: str = "NEKF",
                 backend: str = "auto", initial_Tc: float | None = None, changes: ChangeDetection | None = None):
        try:
            initial = [float(initial_T2)]
        except (TypeError, ValueError):
            raise EstimatorConfigError("initial_T2", "one load time constant in seconds", initial_T2) from None
        super().__init__(config, initial, name=name, backend=backend,
                         initial_Tc=None if initial_Tc is None else [initial_Tc], changes=changes)

    @property
    def member_names(self) -> list[str]:
        return [self.name]

    def filter_names(self, runs: int) -> list[str]:
        return [self.name] if runs == 1 else [f"{self.name}[run {r}]" for r in range(runs)]

    @property
    def member_labels(self) -> list[str]:
        return []  # a single filter is its own only member: no member columns

    def _native_engine(self):
        from .native.mnekf import NativeMNEKF

        return NativeMNEKF(self, self.LAYER)

    def _initial_scores(self, runs: int) -> np.ndarray:
        return np.zeros((runs, 1))

    def _weigh(self, state: RunState, y: np.ndarray) -> np.ndarray:
        return np.ones((state.runs, 1))
