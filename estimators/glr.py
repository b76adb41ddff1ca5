"""Generalised likelihood ratios on the signatures of jumps (Willsky and Jones, 1976).

Both tests of the estimators, the change of the load (:mod:`estimators.changes`) and the load
step (:mod:`estimators.load_steps`), are this one computation on a bank of hypotheses.

**Signatures.** Let the filter's state jump by ``beta`` (``q`` values) along the columns of
``E`` (``s x q``) between samples ``k0 - 1`` and ``k0``. The filter, not told, carries in its
prior error ``x - x(k|k-1)`` the extra ``D(k) beta``, where the *signatures* ``D`` follow the
filter's own error dynamics::

    D(k0) = E,    D <- (I - K(k) C) D   at the update,    D <- F(k) D   at the prediction

(``K`` the update's gain, ``F`` the prediction's Jacobian at ``x(k|k)``), and its innovation
``eps(k)`` (variance ``S(k)``) the extra ``rho(k) beta`` with ``rho = C D``, the ``w1`` row of
``D``. From the onset on, with

    a = sum rho^T eps / S,      J = sum rho^T rho / S,

the log-likelihood of the jump, maximised over ``beta``, rises by ``a^T J^-1 a / 2``, at
``beta = J^-1 a`` with covariance ``J^-1``.

**Nuisance columns.** Some columns are jumps that may have happened too but are not under
test (a step of the load torque beside a change of 1/T2). Profiled out, the statistic of the
tested column ``t`` is

    lambda = a^T J^-1 a - a_N^T J_NN^-1 a_N = (a_t - J_tN J_NN^-1 a_N)^2 / (J_tt - J_tN J_NN^-1 J_Nt),

the Schur complement of the nuisance block. It is computed from ``J = L diag(d) L^T`` with the
nuisance columns first and ``t`` last (``y = L^-1 a``): ``lambda = y_t^2 / d_t``. Where the
filter's model holds and nothing jumped, ``lambda`` of one hypothesis is chi-squared with one
degree of freedom; a column whose pivot is not positive (no information yet) is left out, and
a tested pivot that is not positive gives 0.

**Jumps already corrected.** A column may be added to a hypothesis after its onset: a load step
found (onset ``k1``, found at ``kf``) enters every change hypothesis that spans it, as a
nuisance with its own signature, and its sums from ``max(k0, k1)`` to ``kf`` come from the
projections kept of the last ``ring`` samples. When found, the filter was corrected by the
step's estimate ``c`` (``x += D c``): its later innovations lack ``rho c``, so the hypothesis
adds it back, ``eps' = eps + sum rho_j c_j`` (``applied``), and stays the linear model of a
filter that was never corrected; a correction by the hypothesis' own estimate moves the state
by ``D (beta - c)``.

The arrays are those of ``mnekf_glr`` (:mod:`estimators.layout`); the native kernel works on
them in the same order of operations (``estimators/native/kernel.c``).
"""

from __future__ import annotations

import numpy as np

from .layout import allocate
from .two_mass_model import W1


class SignatureBank:
    """``slots`` hypotheses per filter for ``filters`` filters of ``states`` states, each of up
    to ``columns`` columns, the projections of the last ``ring`` samples kept (0: none).

    Per sample: :meth:`accumulate` on the prior innovations, :meth:`through_update` with the
    update's gains, :meth:`through_prediction` with the prediction's Jacobians.
    """

    def __init__(self, filters: int, slots: int, columns: int, states: int, ring: int, arrays: dict | None = None):
        self.dims = {"filters": filters, "slots": slots, "columns": columns, "states": states, "ring": ring}
        self.arrays = allocate("mnekf_glr", self.dims) if arrays is None else arrays
        for name, array in self.arrays.items():
            setattr(self, name, array)

    # -- hypotheses --------------------------------------------------------------

    def begin(self, filters: np.ndarray, slot: int, directions: np.ndarray, onset: int) -> None:
        """Hypothesis ``slot`` of the ``filters`` (a mask or indices) starts at ``onset`` with
        the columns ``directions`` ``(len(filters), q, states)``: ``D(k0) = E``."""
        q = directions.shape[-2]
        self.D[filters, slot] = 0.0
        self.D[filters, slot, :q] = directions
        self.a[filters, slot] = 0.0
        self.J[filters, slot] = 0.0
        self.applied[filters, slot] = 0.0
        self.used[filters, slot] = q
        self.onset[filters, slot] = onset

    def clear(self, filters) -> None:
        """Every hypothesis of ``filters`` ends."""
        for name in ("D", "a", "J", "applied", "used"):
            self.arrays[name][filters] = 0.0
        self.onset[filters] = -1.0

    @property
    def active(self) -> np.ndarray:
        """``(filters, slots)``: hypotheses followed."""
        return self.onset >= 0

    # -- the recursion -----------------------------------------------------------

    def accumulate(self, sample: int, eps: np.ndarray, S: np.ndarray) -> None:
        """The sums on the prior innovations ``eps`` ``(filters,)`` of variances ``S``, the
        corrections already applied added back; the projections kept in the ring."""
        rho = self.D[..., W1]  # (filters, slots, columns)
        active = self.active
        restored = eps[:, None].copy()
        for c in range(rho.shape[-1]):  # in the kernel's order
            restored = restored + rho[..., c] * self.applied[..., c]
        w = restored / S[:, None]
        self.a += np.where(active[..., None], rho * w[..., None], 0.0)
        self.J += np.where(active[..., None, None], rho[..., :, None] * rho[..., None, :] / S[:, None, None, None], 0.0)
        if self.dims["ring"]:
            at = sample % self.dims["ring"]
            self.rho[:, at] = np.where(active[..., None], rho, 0.0)
            self.eps[:, at] = eps
            self.S[:, at] = S

    def through_update(self, K: np.ndarray) -> None:
        """``D <- (I - K C) D`` with the update's gains ``K`` ``(filters, states)``."""
        self.D -= K[:, None, None, :] * self.D[..., W1][..., None]

    def through_prediction(self, F: np.ndarray) -> None:
        """``D <- F D`` with the prediction's Jacobians ``F`` ``(filters, states, states)``,
        summed over the states in order as the kernel sums them."""
        D = F[:, None, None, :, 0] * self.D[..., 0, None]
        for j in range(1, D.shape[-1]):
            D += F[:, None, None, :, j] * self.D[..., j, None]
        self.D[...] = D

    # -- statistics --------------------------------------------------------------

    def statistic(self, tested: int) -> np.ndarray:
        """``lambda`` ``(filters, slots)`` of column ``tested`` with every other column in use a
        nuisance (0 for free slots)."""
        used = self.used.astype(int)
        out = np.zeros(used.shape)
        for q in np.unique(used[used > tested]):
            where = used == q
            order = [c for c in range(q) if c != tested] + [tested]
            _, d, y = _ldl(self.J[where][:, order][:, :, order], self.a[where][:, order])
            out[where] = np.divide(y[:, -1] * y[:, -1], d[:, -1], out=np.zeros(len(d)), where=d[:, -1] > 0.0)
        return out

    def estimate(self, f: int, h: int) -> tuple[np.ndarray, np.ndarray]:
        """Hypothesis ``h`` of filter ``f``: the jumps ``beta = J^-1 a`` ``(q,)`` and their
        covariance ``J^-1`` ``(q, q)`` over its ``q`` columns (columns without information: 0)."""
        q = int(self.used[f, h])
        return _inverse(self.J[f, h, :q, :q], self.a[f, h, :q])

    # -- a column added after the onset -----------------------------------------

    def add_column(self, f: int, column: np.ndarray, applied: float, onset: int, sample: int,
                   rho_history: np.ndarray, min_age: int = 0) -> None:
        """A jump at ``onset``, found and corrected by ``applied`` at ``sample``, enters the
        hypotheses of filter ``f`` at least ``min_age`` samples old at its onset as a nuisance
        column: its signature now ``column`` ``(states,)``, its projections ``rho_history``
        ``(ring,)`` (those of ``onset .. sample`` at their ring positions); the sums from
        ``max(k0, onset)`` to ``sample`` from the ring. A hypothesis with no column free ends."""
        ring = self.dims["ring"]
        if not sample - onset < ring:
            raise ValueError(f"a column begun {sample - onset} samples ago, beyond the ring of {ring}")
        for h in np.flatnonzero(self.active[f]):
            if onset - self.onset[f, h] < min_age:
                continue
            c = int(self.used[f, h])
            if c == self.dims["columns"]:
                self.clear_slot(f, h)
                continue
            for k in range(max(int(self.onset[f, h]), onset), sample + 1):
                at = k % ring
                rho, r_new, S = self.rho[f, at, h], rho_history[at], self.S[f, at]
                restored = self.eps[f, at]
                for j in range(c):
                    restored = restored + rho[j] * self.applied[f, h, j]
                self.a[f, h, c] += r_new * (restored / S)
                for j in range(c):
                    self.J[f, h, j, c] += rho[j] * r_new / S
                    self.J[f, h, c, j] = self.J[f, h, j, c]
                self.J[f, h, c, c] += r_new * r_new / S
                self.rho[f, at, h, c] = r_new
            self.D[f, h, c] = column
            self.applied[f, h, c] = applied
            self.used[f, h] = c + 1

    def clear_slot(self, f: int, h: int) -> None:
        for name in ("D", "a", "J", "applied", "used"):
            self.arrays[name][f, h] = 0.0
        self.onset[f, h] = -1.0


def _ldl(J: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(L, d, y)`` of ``J = L diag(d) L^T`` (unit lower triangular ``L``, pivots ``d``) and
    ``y = L^-1 a``, batched ``(B, q, q)``, ``(B, q)``; a column whose pivot is not positive is
    left out of the later ones (its ``L`` entries 0). Crout's order, as the kernel's:
    ``w_jk = J_jk - sum_m L_km w_jm``, ``L_jk = w_jk / d_k``, ``d_j = J_jj - sum_k L_jk w_jk``."""
    B, q = a.shape
    L = np.zeros((B, q, q))
    W = np.zeros((B, q, q))
    d = np.zeros((B, q))
    y = np.zeros((B, q))
    for j in range(q):
        L[:, j, j] = 1.0
        dj = J[:, j, j].copy()
        yj = a[:, j].copy()
        for k in range(j):
            w = J[:, j, k].copy()
            for m in range(k):
                w = w - L[:, k, m] * W[:, j, m]
            W[:, j, k] = w
            L[:, j, k] = np.divide(w, d[:, k], out=np.zeros(B), where=d[:, k] > 0.0)
            dj = dj - L[:, j, k] * w
            yj = yj - L[:, j, k] * y[:, k]
        d[:, j], y[:, j] = dj, yj
    return L, d, y


def _inverse(J: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(J^-1 a, J^-1)`` of one ``(q, q)`` information matrix from its :func:`_ldl`:
    ``J^-1 = G^T diag(1/d) G`` with ``G = L^-1``, the columns without information (pivot not
    positive) given 0; sums in the kernel's order."""
    q = len(a)
    L, d, y = (v[0] for v in _ldl(J[None], a[None]))
    inv_d = [1.0 / d[k] if d[k] > 0.0 else 0.0 for k in range(q)]
    G = np.eye(q)
    for j in range(q):
        for i in range(j + 1, q):
            s = 0.0
            for k in range(j, i):
                s = s + L[i, k] * G[k, j]
            G[i, j] = -s
    cov = np.zeros((q, q))
    beta = np.zeros(q)
    for i in range(q):
        b = 0.0
        for k in range(i, q):
            b = b + G[k, i] * (y[k] * inv_d[k])
        beta[i] = b
        for j in range(q):
            c = 0.0
            for k in range(max(i, j), q):
                c = c + G[k, i] * (inv_d[k] * G[k, j])
            cov[i, j] = c
    return beta, cov
