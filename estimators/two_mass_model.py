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

With the shaft identified as well (``joint``, ``identify: [T2, Tc]``) the state gains a
sixth entry, ``psi = (1/T1 + 1/T2)/Tc``: the square of the shaft's resonance
``w_r = sqrt((1/T1 + 1/T2)/Tc)`` (rad/s), a random walk like 1/T2, and ``Tc`` is
``(1/T1 + 1/T2)/psi``. The resonance rather than ``1/Tc`` because it is what the data show
directly (the oscillation of w1 after every torque step), whatever T2: with ``1/Tc`` as the
state its estimate and that of 1/T2 are strongly correlated through the product
``(1/T1 + 1/T2)/Tc`` (the documentation's "The estimators" has the comparison). Joint
identification uses the exact zero-order hold.

With the motor's time constant identified as well (``motor``, ``identify: [T1, T2]`` or
``[T1, T2, Tc]``) the last entry of the state is ``eta = 1/T1``, a random walk like 1/T2, and
``T1`` is only its initial value. ``1/T1`` rather than ``T1`` because it multiplies the torque
in the motor's equation, as ``1/T2`` multiplies the shaft torque in the load's: the transfer
from ``me`` to ``w1`` fixes the total inertia, the resonance and the anti-resonance, and so
all three time constants, where the data make the shaft ring (the documentation's
"Identifying the motor too" has where they do not). It too needs the exact zero-order hold.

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
    ``(d expm(M*Ts)/d(1/T2)) z(k)``. Both come in closed form (``zoh_blocks``, generated
    with the native kernel's C from one sympy derivation: ``estimators/native/generate.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .zoh_closed_form import zoh_blocks, zoh_blocks_joint, zoh_blocks_joint_T1, zoh_blocks_T1

W1, W2, MS, ML, INV_T2, PSI = range(6)  # eta = 1/T1, where identified, is the last entry
N_STATES = 5  # the state identifying T2; one more with the shaft, one more with T1 (``TwoMassModel.states``)
DISCRETISATIONS = ("euler", "substeps", "zoh")


@dataclass(frozen=True)
class TwoMassModel:
    """The known parameters of the filters' model (per unit, seconds); ``joint``: the
    shaft is identified too (the state carries ``psi``, ``Tc`` is only its initial value);
    ``motor``: T1 is identified too (the state ends with ``eta = 1/T1``, ``T1`` is only its
    initial value)."""

    T1: float
    Tc: float
    Ts: float
    discretisation: str = "euler"
    substeps: int = 10
    joint: bool = False
    motor: bool = False

    @property
    def states(self) -> int:
        """The length of the state: 5, one more with the shaft identified, one more with T1."""
        return N_STATES + int(self.joint) + int(self.motor)

    @property
    def inv_T1_at(self) -> int | None:
        """Where ``eta = 1/T1`` is in the state (the last entry), None where T1 is known."""
        return self.states - 1 if self.motor else None

    def inverse_T1(self, x: np.ndarray):
        """``1/T1`` of states ``(..., s)``: the state's eta, or the known one."""
        return x[..., self.states - 1] if self.motor else 1.0 / self.T1

    def shaft_time_constant(self, x: np.ndarray) -> np.ndarray:
        """``Tc = (1/T1 + 1/T2)/psi`` of states with the shaft identified."""
        return (self.inverse_T1(x) + x[..., INV_T2]) / x[..., PSI]

    def theta_jump(self, x: np.ndarray) -> np.ndarray:
        """The direction in the state of a jump of ``theta = 1/T2`` at states ``x`` ``(..., s)``:
        ``e_theta``, and with the shaft identified ``e_psi psi / (1/T1 + theta)`` besides, since
        ``psi = (1/T1 + theta)/Tc`` moves with theta at a fixed shaft (T1 held)."""
        direction = np.zeros_like(x)
        direction[..., INV_T2] = 1.0
        if self.joint:
            direction[..., PSI] = x[..., PSI] / (self.inverse_T1(x) + x[..., INV_T2])
        return direction

    def derivative(self, x: np.ndarray, u) -> np.ndarray:
        """Right-hand side ``f(x, u)`` of the continuous extended model (Eq. 5)."""
        dx = np.zeros_like(x)
        dx[..., W1] = (u - x[..., MS]) / self.T1
        dx[..., W2] = x[..., INV_T2] * (x[..., MS] - x[..., ML])
        dx[..., MS] = (x[..., W1] - x[..., W2]) / self.Tc
        return dx

    def jacobian_template(self, batch: tuple[int, ...], h: float) -> np.ndarray:
        """``I + h*J`` (Eq. 9 for ``h = Ts``) with the entries that do not depend on the state
        filled in; ``J = df/dx`` of Eq. (5) has, besides them, ``dw2'/dms = 1/T2``,
        ``dw2'/dmL = -1/T2`` and ``dw2'/d(1/T2) = ms - mL`` (set by :meth:`transition`)."""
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
        deta = None
        if self.motor:
            T1 = 1.0 / x[..., self.inv_T1_at]
            if self.joint:
                phi, dphi, dpsi, deta = zoh_blocks_joint_T1(theta, x[..., PSI], T1, self.Ts)
            else:
                phi, dphi, deta = zoh_blocks_T1(theta, T1, self.Tc, self.Ts)
        elif self.joint:
            phi, dphi, dpsi = zoh_blocks_joint(theta, x[..., PSI], self.T1, self.Ts)
        else:
            phi, dphi = zoh_blocks(theta, self.T1, self.Tc, self.Ts)
        z = np.empty(batch + (5,))
        z[..., :4] = x[..., :4]
        z[..., 4] = u
        new = x.copy()
        new[..., :3] = np.einsum("...ij,...j->...i", phi, z)
        F = np.zeros(batch + (self.states, self.states))
        F[..., :3, :4] = phi[..., :, :4]
        F[..., :3, INV_T2] = np.einsum("...ij,...j->...i", dphi, z)
        if self.joint:
            F[..., :3, PSI] = np.einsum("...ij,...j->...i", dpsi, z)
        if deta is not None:
            F[..., :3, self.inv_T1_at] = np.einsum("...ij,...j->...i", deta, z)
        for i in range(ML, self.states):
            F[..., i, i] = 1.0
        return new, F
