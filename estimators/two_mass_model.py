"""The filters' model of the two-mass drive and its discretisations.

Symbols follow the paper (Wróbel et al., Energies 2026, 19, 28): ``w1``, ``w2`` motor
and load speed, ``ms`` shaft torque, ``mL`` load torque, ``me`` electromagnetic torque,
``T1``, ``T2``, ``Tc`` time constants, all per unit; ``Ts`` the sampling time.

Extended state (Eq. 4): ``x = [w1, w2, ms, mL, 1/T2]``, input ``u = me``, output
``y = w1``. Continuous model (Eq. 5-7, with Eq. 1-3):

    dw1/dt = (me - ms)/T1
    dw2/dt = (ms - mL)/T2
    dms/dt = (w1 - w2)/Tc
    dmL/dt = 0,  d(1/T2)/dt = 0        (random walks driven by the process noise)

Every function works on a batch: ``x`` has shape ``(..., 5)``, ``u`` broadcasts against
``x[..., 0]``; the Jacobians have shape ``(..., 5, 5)``.

Three discretisations of the step ``x(k) -> x(k+1)`` over ``Ts`` with ``u`` held:

``euler`` (the paper's, Eq. 8-9)
    ``x + Ts*f(x, u)``, Jacobian ``F = I + Ts*J(x)``.
``substeps``
    ``N`` Euler steps of ``Ts/N``; the Jacobian is the chained product of the sub-step
    Jacobians, so it is the exact derivative of the sub-stepped map.
``zoh``
    exact zero-order-hold solution of the model, which is linear in ``[w1, w2, ms, mL]``
    for a fixed ``1/T2``: with ``z = [w1, w2, ms, mL, me]`` and ``dz/dt = M(1/T2) z``,
    ``z(k+1) = expm(M*Ts) z(k)``. The column of the Jacobian for ``1/T2`` is
    ``(d expm(M*Ts)/d(1/T2)) z(k)``. Both come in closed form (:func:`zoh_blocks`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

W1, W2, MS, ML, INV_T2 = range(5)
N_STATES = 5
DISCRETISATIONS = ("euler", "substeps", "zoh")


@dataclass(frozen=True)
class TwoMassModel:
    """The known parameters of the filters' model (per unit, seconds)."""

    T1: float
    Tc: float
    Ts: float
    discretisation: str = "euler"
    substeps: int = 10

    def derivative(self, x: np.ndarray, u) -> np.ndarray:
        """Right-hand side ``f(x, u)`` of the continuous extended model (Eq. 5)."""
        dx = np.zeros_like(x)
        dx[..., W1] = (u - x[..., MS]) / self.T1
        dx[..., W2] = x[..., INV_T2] * (x[..., MS] - x[..., ML])
        dx[..., MS] = (x[..., W1] - x[..., W2]) / self.Tc
        return dx

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """``J = df/dx`` of the continuous model; ``I + Ts*J`` is Eq. (9)."""
        J = np.zeros(x.shape + (N_STATES,))
        J[..., W1, MS] = -1.0 / self.T1
        J[..., W2, MS] = x[..., INV_T2]
        J[..., W2, ML] = -x[..., INV_T2]
        J[..., W2, INV_T2] = x[..., MS] - x[..., ML]
        J[..., MS, W1] = 1.0 / self.Tc
        J[..., MS, W2] = -1.0 / self.Tc
        return J

    def jacobian_template(self, batch: tuple[int, ...], h: float) -> np.ndarray:
        """``I + h*J`` with the entries that do not depend on the state filled in."""
        F = np.zeros(batch + (N_STATES, N_STATES))
        idx = np.arange(N_STATES)
        F[..., idx, idx] = 1.0
        F[..., W1, MS] = -h / self.T1
        F[..., MS, W1] = h / self.Tc
        F[..., MS, W2] = -h / self.Tc
        return F

    def transition(self, x: np.ndarray, u, F: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The discrete step: ``(x(k+1), F(k))`` with ``F = d x(k+1) / d x(k)``.

        For ``euler`` a buffer ``F`` from :meth:`jacobian_template` (with ``h = Ts``) may
        be passed; its state-dependent entries are overwritten and it is returned.
        """
        if self.discretisation == "euler":
            return self._euler(x, u, self.Ts, F)
        if self.discretisation == "substeps":
            return self._substeps(x, u)
        return self._zoh(x, u)

    def _euler(self, x, u, h, F=None):
        if F is None:
            F = self.jacobian_template(x.shape[:-1], h)
        theta = x[..., INV_T2]
        ms = x[..., MS]
        # the three entries of Eq. (9) that depend on the state
        F[..., W2, MS] = h * theta
        F[..., W2, ML] = -F[..., W2, MS]
        F[..., W2, INV_T2] = h * (ms - x[..., ML])
        new = x.copy()
        new[..., W1] += (h / self.T1) * (u - ms)
        new[..., W2] += F[..., W2, INV_T2] * theta
        new[..., MS] += (h / self.Tc) * (x[..., W1] - x[..., W2])
        return new, F

    def _substeps(self, x, u):
        h = self.Ts / self.substeps
        x, F = self._euler(x, u, h)
        for _ in range(self.substeps - 1):
            x, F_step = self._euler(x, u, h)
            F = F_step @ F
        return x, F

    def _zoh(self, x, u):
        batch = x.shape[:-1]
        theta = x[..., INV_T2]
        phi, dphi = zoh_blocks(theta, self.T1, self.Tc, self.Ts)
        z = np.empty(batch + (5,))
        z[..., :4] = x[..., :4]
        z[..., 4] = u
        new = x.copy()
        new[..., :3] = np.einsum("...ij,...j->...i", phi, z)
        F = np.zeros(batch + (N_STATES, N_STATES))
        F[..., :3, :4] = phi[..., :, :4]
        F[..., :3, INV_T2] = np.einsum("...ij,...j->...i", dphi, z)
        F[..., ML, ML] = 1.0
        F[..., INV_T2, INV_T2] = 1.0
        return new, F


def zoh_blocks(theta, T1: float, Tc: float, t: float):
    """Rows ``w1, w2, ms`` of ``expm(M t)`` and of its derivative by ``theta = 1/T2``.

    ``M`` is the model's matrix acting on ``z = [w1, w2, ms, mL, me]`` (``mL`` and ``me``
    constant over the step). Its eigenvalues are 0 (three times) and ``+/- j w`` with
    ``w^2 = (1/T1 + theta)/Tc``, the shaft resonance, so ``expm(M t)`` is the inverse
    Laplace transform of ``(sI - M)^-1``: affine in ``t``, ``cos(w t)`` and ``sin(w t)``.
    The expressions below were derived with sympy (inverse Laplace transform, then
    ``d/dtheta = (1/(2 w Tc)) d/dw``) and printed after common-subexpression elimination;
    the tests check them against scipy's ``expm`` of Van Loan's block matrix.
    """
    theta = np.asarray(theta, dtype=float)
    w = np.sqrt((1.0 / T1 + theta) / Tc)
    phi = np.empty(theta.shape + (3, 5))
    dphi = np.empty(theta.shape + (3, 5))
    c0 = w**2
    c1 = T1*Tc
    c2 = c0*c1
    c3 = t*w
    c4 = np.cos(c3)
    c5 = c4 - 1
    c6 = 1/c0
    c7 = 1/T1
    c8 = 1/Tc
    c9 = c7*c8
    c10 = c6*c9
    c11 = -c10*c5
    c12 = np.sin(c3)
    c13 = c12/w
    c14 = c13*c7
    c15 = -c12
    c16 = c15 + c3
    c17 = c2 - 1
    c18 = T1**(-2)
    c19 = w**3
    c20 = 1/c19
    c21 = c18*c20*c8
    c22 = c17*c21
    c23 = -c10 + c4*c6*c7*c8 - c5
    c24 = c13*c8
    c25 = c12*c3
    c26 = (1/2)*c25 + c5
    c27 = Tc**(-2)
    c28 = c27/w**4
    c29 = c28*c7
    c30 = c26*c29
    c31 = c3*c4
    c32 = c15 + c31
    c33 = -c32
    c34 = c20*c9
    c35 = -3*c12 + 2*c3 + c31
    c36 = -T1*Tc*c19*c4*t + c12*c2 + c35
    c37 = (1/2)*c27
    c38 = w**(-5)
    c39 = c18*c37*c38
    c40 = c1*c12*c19*t - c25 - 2*c4 + 2
    c41 = (1/2)*c29
    c42 = c40*c41
    c43 = c12*c34
    c44 = (1/2)*c4*t
    c45 = (1/2)*c13 + c44
    c46 = c18*c28
    c47 = c20*c37
    phi[..., 0, 0] = c10*(c2 + c5)
    phi[..., 0, 1] = c11
    phi[..., 0, 2] = -c14
    phi[..., 0, 3] = -c16*c22
    phi[..., 0, 4] = c21*(c12 + c17*c3)
    phi[..., 1, 0] = c23
    phi[..., 1, 1] = c10*(c17*c4 + 1)
    phi[..., 1, 2] = c14*c17
    phi[..., 1, 3] = c22*(-c12*c17 - c3)
    phi[..., 1, 4] = c16*c22
    phi[..., 2, 0] = c24
    phi[..., 2, 1] = -c24
    phi[..., 2, 2] = c4
    phi[..., 2, 3] = c23
    phi[..., 2, 4] = c11
    dphi[..., 0, 0] = -c26*c29
    dphi[..., 0, 1] = c30
    dphi[..., 0, 2] = (1/2)*c33*c34
    dphi[..., 0, 3] = -c36*c39
    dphi[..., 0, 4] = c35*c39
    dphi[..., 1, 0] = c42
    dphi[..., 1, 1] = -c40*c41
    dphi[..., 1, 2] = -c10*c44 + (1/2)*c43 + c45
    dphi[..., 1, 3] = (3/2)*c12*c18*c27*c38 + c4*c6*c7*c8*t - c43 - c44*c46 - c45 - c46*t
    dphi[..., 1, 4] = c36*c39
    dphi[..., 2, 0] = c32*c47
    dphi[..., 2, 1] = c33*c47
    dphi[..., 2, 2] = -1/2*c24*t
    dphi[..., 2, 3] = c42
    dphi[..., 2, 4] = c30
    return phi, dphi
