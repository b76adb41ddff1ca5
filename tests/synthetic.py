"""Synthetic drive data for the estimator tests, from an independent simulator.

The closed loop of the two-mass plant (Eq. 1-3) with a sampled version of the project's
state controller: at each sample t_k = k*Ts the controller reads w1, w2, ms and sets me,
which is then held until t_{k+1} (a digital drive). The plant between samples is
integrated by scipy's RK45 at rtol 1e-10, not by any of the filters' discretisations. With
the input truly held over each step, an exact zero-order-hold filter model has no
discretisation error; the filters' Euler model has.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp

T1, TC, T2N, TS = 0.203, 0.0026, 0.203, 0.005


@dataclass(frozen=True)
class DriveData:
    time: np.ndarray
    me: np.ndarray  # input held over [t_k, t_k+1)
    w1: np.ndarray  # true states at t_k
    w2: np.ndarray
    ms: np.ndarray
    mL: np.ndarray
    T2: float

    def measured_w1(self, std: float, seed: int) -> np.ndarray:
        return self.w1 + np.random.default_rng(seed).normal(0.0, std, self.w1.shape)


def reference(t: float, period: float = 1.5) -> float:
    """Speed reversals +/-1 pu every ``period`` s, starting at 0.05 s."""
    if t < 0.05:
        return 0.0
    return 1.0 if int((t - 0.05) // period) % 2 == 0 else -1.0


def load(t: float) -> float:
    return 0.0 if t < 0.5 else (0.6 if int((t - 0.5) // 2.0) % 2 == 0 else 0.2)


@lru_cache(maxsize=16)
def simulate(T2: float, duration: float, omega0: float = 40.0, xi: float = 0.7) -> DriveData:
    T2d = T2N
    KI = T1 * T2d * TC * omega0**4
    KP = 4 * xi * T1 * T2d * TC * omega0**3
    k1 = ((4 * xi**2 + 2) * T1 * T2d * TC * omega0**2 - T1 - T2d) / T2d
    k2 = 4 * xi * T1 * omega0
    n = int(round(duration / TS)) + 1
    time = np.arange(n) * TS
    x = np.zeros(3)
    integral = 0.0
    out = np.zeros((n, 5))
    for k, t in enumerate(time):
        error = reference(t) - x[1]
        demand = KP * error + integral - k1 * x[2] - k2 * (x[0] - x[1])
        me = min(max(demand, -3.0), 3.0)
        # back-calculation anti-windup, sampled
        integral += TS * (KI * error + (me - demand) * KI / KP)
        m_load = load(t)
        out[k] = (me, x[0], x[1], x[2], m_load)
        if k + 1 < n:
            def rhs(_t, s):
                return [(me - s[2]) / T1, (s[2] - m_load) / T2, (s[0] - s[1]) / TC]

            x = solve_ivp(rhs, (t, t + TS), x, rtol=1e-10, atol=1e-12, method="RK45").y[:, -1]
    return DriveData(time, out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4], T2)
