"""A bank of NEKFs advanced together: one set of array operations per sample.

The first layer of the MNEKF (and of the baselines) is ``n`` extended Kalman filters
that share the model, ``Q``, ``R`` and ``P0`` and differ in their initial state. The
bank holds their states as an ``(n, s)`` array and their covariances as ``(n, s, s)``
(``s`` = 5, one more with the shaft identified, one more with T1)
and advances them with batched numpy operations, never a Python loop over filters.

Per sample ``k`` (measurement ``y = w1(k)``, input ``u = me(k)`` held until ``k+1``):

update (the measurement is the scalar ``y = C x``, ``C = [1, 0, 0, 0, 0]``)::

    S = C P C^T + R,   K = P C^T / S,   x = x + K (y - C x)
    P = (I - K C) P (I - K C)^T + K R K^T          (Joseph form)

prediction (Eq. 8-10)::

    x(k+1|k) = f_d(x(k|k), u(k)),   F = d f_d / d x at x(k|k)
    P(k+1|k) = F P F^T + Q     (D Q D while the walk is opened, :mod:`estimators.opening`)

Both covariance updates are symmetrised, ``P = (P + P^T)/2``, so that round-off cannot
make ``P`` drift away from symmetry. After each of them ``1/T2`` is clipped into the
configured physical interval (see :class:`~estimators.config.FilterConfig`).
"""

from __future__ import annotations

import numpy as np

from .config import FilterConfig
from .errors import FilterDivergedError
from .opening import advance_age, excess_predict, excess_update, opened_Q, walk_scale
from .two_mass_model import INV_T2, ML, PSI, W1


class FilterBank:
    """``n`` NEKFs with shared settings, states ``(n, s)``, covariances ``(n, s, s)``.

    ``names`` label the filters in divergence errors (default ``NEKF1`` ... ``NEKFn``). After
    :meth:`update` the bank holds each filter's ``innovation``, its variance ``innovation_variance``
    and the gain ``K`` ``(n, s)``; after :meth:`predict` the Jacobians ``F`` ``(n, s, s)`` it used
    (what the GLR tests propagate their signatures with).
    """

    def __init__(self, config: FilterConfig, initial_states: np.ndarray, names: list[str] | None = None):
        if not isinstance(config, FilterConfig):
            raise TypeError("config must be a FilterConfig")
        states = np.array(initial_states, dtype=float)
        if states.ndim != 2 or states.shape[1] != config.states or states.shape[0] < 1:
            raise ValueError(f"initial_states: expected an (n, {config.states}) array with n >= 1, "
                             f"got shape {states.shape}")
        self.config = config
        self.model = config.model
        self.n = states.shape[0]
        self.names = list(names) if names is not None else [f"NEKF{i + 1}" for i in range(self.n)]
        if len(self.names) != self.n:
            raise ValueError(f"names: expected {self.n} names, got {len(self.names)}")
        self.initial_states = states.copy()
        self.x = states.copy()
        self.P = np.broadcast_to(config.P0, (self.n, config.states, config.states)).copy()
        self._R = float(config.R)
        self._Q = np.array(config.Q)
        self._F = (
            self.model.jacobian_template((self.n,), config.Ts) if config.discretisation == "euler" else None
        )
        self._lo, self._hi = (float(v) for v in config.inv_T2_bounds)
        self._psi_bounds = config.psi_bounds if config.joint else None
        self._inv_T1_bounds = config.inv_T1_bounds if config.motor else None
        self._opening = config.opening
        self._open_samples = None if config.opening is None else config.opening.samples(config.Ts)
        self.age = np.full(self.n, -1.0)  # the opening's clock (estimators.opening)
        self.walk = np.ones(self.n)  # the factor g of the last prediction's walk of 1/T2
        self.E = None if config.opening is None else np.zeros_like(self.P)  # the opening's part of P
        self.innovation = np.zeros(self.n)
        self.innovation_variance = np.ones(self.n)
        self.K = np.zeros((self.n, config.states))
        self.F = np.zeros((self.n, config.states, config.states))

    def prior_innovation(self, y) -> tuple[np.ndarray, np.ndarray]:
        """``(y - w1(k|k-1), C P C^T + R)`` of every filter before its update."""
        return y - self.x[:, W1], self.P[:, W1, W1] + self._R

    def update(self, y) -> None:
        """Measurement update with ``y`` (scalar, or one value per filter).

        With ``C = e1`` the Joseph form needs no matrix product: ``(I - K C) P`` is
        ``A = P - K p^T`` with ``p = C P`` (row 0 of P), and right-multiplying ``A`` by
        ``(I - K C)^T`` then adding ``K R K^T`` gives ``A + (R K - a) K^T`` with
        ``a = A C^T``. This is the arithmetic of the full products without their exact
        multiplications by 0 and 1.
        """
        P = self.P
        p = P[:, W1, :]
        S = p[:, W1] + self._R
        K = p / S[:, None]
        innovation = y - self.x[:, W1]
        self.x += K * innovation[:, None]
        A = P - K[:, :, None] * p[:, None, :]
        P = A + (self._R * K - A[:, :, W1])[:, :, None] * K[:, None, :]
        P += P.transpose(0, 2, 1)
        P *= 0.5
        self.P = P
        self._clip()
        if self.E is not None:
            self.E = excess_update(self.E, K)
        self.innovation = innovation
        self.innovation_variance = S
        self.K = K

    def predict(self, u, q_load: np.ndarray | None = None) -> None:
        """Propagate every filter over one Ts with the input ``u`` held (Eq. 8-10); ``q_load``
        (one per filter) in place of ``Q[mL, mL]`` where the load-step test set each filter's
        random walk of the load (:mod:`estimators.load_steps`)."""
        opening = self._opening
        if opening is not None:  # the walk of 1/T2 by the members' age, from the posterior P
            advance_age(opening, self.age, self.P[:, INV_T2, INV_T2], self.config.P0[INV_T2, INV_T2])
            self.walk = walk_scale(opening, self._open_samples, self.age)
            self.age[self.age >= 0] += 1.0
        self.x, F = self.model.transition(self.x, u, self._F)
        P = F @ self.P @ F.transpose(0, 2, 1)
        P += P.transpose(0, 2, 1)
        P *= 0.5
        if q_load is None and opening is None:
            P += self._Q
        else:
            Q = np.broadcast_to(self._Q, P.shape).copy()
            if q_load is not None:
                Q[:, ML, ML] = q_load
            if opening is None:
                P += Q
            else:
                opened = opened_Q(Q, self.walk)
                P += opened
                self.E = excess_predict(self.E, F, Q, opened)
        self.P = P
        self.F = F
        self._clip()

    def band(self) -> np.ndarray:
        """The covariances the reported bands come from, ``(n, s, s)``: ``P`` less the opening's part
        (:mod:`estimators.opening`), ``P`` itself without an opening."""
        return self.P if self.E is None else self.P - self.E

    def _clip(self) -> None:
        theta = self.x[:, INV_T2]
        np.maximum(theta, self._lo, out=theta)
        np.minimum(theta, self._hi, out=theta)
        if self._psi_bounds is not None:
            psi = self.x[:, PSI]
            np.maximum(psi, self._psi_bounds[0], out=psi)
            np.minimum(psi, self._psi_bounds[1], out=psi)
        if self._inv_T1_bounds is not None:
            eta = self.x[:, -1]
            np.maximum(eta, self._inv_T1_bounds[0], out=eta)
            np.minimum(eta, self._inv_T1_bounds[1], out=eta)

    def reset(self, indices) -> None:
        """Put the selected filters' identified parameters (``1/T2``, and psi and 1/T1 where
        identified) back to their initial values, ``P`` to ``P0`` and the opening's age to its
        start."""
        indices = np.asarray(indices, dtype=int)
        self.x[indices, INV_T2:] = self.initial_states[indices, INV_T2:]
        self.P[indices] = self.config.P0
        self.age[indices] = -1.0
        if self.E is not None:
            self.E[indices] = 0.0

    def check(self, sample: int) -> None:
        """Raise :class:`FilterDivergedError` for the first filter whose state or covariance
        is not finite, or whose covariance is not positive definite."""
        if np.isfinite(self.x).all() and np.isfinite(self.P).all():
            # The Cholesky factorisation exists exactly for positive definite matrices.
            try:
                np.linalg.cholesky(self.P)
                return
            except np.linalg.LinAlgError:
                pass
        finite = np.isfinite(self.x).all(axis=1) & np.isfinite(self.P).all(axis=(1, 2))
        time = sample * self.config.Ts
        for i in range(self.n):
            if not finite[i]:
                raise FilterDivergedError(self.names[i], sample, time, "state or covariance is not finite")
            try:
                np.linalg.cholesky(self.P[i])
            except np.linalg.LinAlgError:
                raise FilterDivergedError(
                    self.names[i], sample, time, "covariance P is no longer positive definite"
                ) from None
