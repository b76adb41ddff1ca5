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


def held_step(x: np.ndarray, me: float, m_load: float, T2: float, t: float, Tc: float = TC) -> np.ndarray:
    """The plant (Eq. 1-3) from t to t + Ts with both torques held, by RK45 at rtol 1e-10."""
    def rhs(_t, s):
        return [(me - s[2]) / T1, (s[2] - m_load) / T2, (s[0] - s[1]) / Tc]

    return solve_ivp(rhs, (t, t + TS), x, rtol=1e-10, atol=1e-12, method="RK45").y[:, -1]


PROFILES = {"reversals": (reference, load)}  # completed below: name -> (speed reference, load torque)


@lru_cache(maxsize=32)
def simulate(T2: float, duration: float, omega0: float = 40.0, xi: float = 0.7, profile: str = "reversals",
             Tc: float = TC, change: tuple[float, ...] | None = None) -> DriveData:
    """The state-controlled drive (pole placement for T2N and the nominal Tc) on a named
    reference and load profile; ``Tc`` the plant's true shaft time constant; ``change``
    ``(time, T2 after)``: the load's T2 jumps at that time (the first sample at or after it)."""
    speed, torque = PROFILES[profile]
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
        error = speed(t) - x[1]
        demand = KP * error + integral - k1 * x[2] - k2 * (x[0] - x[1])
        me = min(max(demand, -3.0), 3.0)
        # back-calculation anti-windup, sampled
        integral += TS * (KI * error + (me - demand) * KI / KP)
        m_load = torque(t)
        out[k] = (me, x[0], x[1], x[2], m_load)
        if k + 1 < n:
            x = held_step(x, me, m_load, T2_at(T2, change, t), t, Tc)
    return DriveData(time, out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4], T2)


def T2_at(T2: float, change: tuple[float, ...] | None, t: float) -> float:
    """The load's T2 over the sample that starts at ``t``: ``change`` ``(time, T2 after)``
    jumps at that time; ``(time, T2 after, seconds)`` moves T2 linearly to the value after
    over that many seconds from that time (a load that drifts, a winder's growing roll)."""
    if change is None or t < change[0] - 1e-9:
        return T2
    if len(change) == 3 and t < change[0] + change[2]:
        return T2 + (change[1] - T2) * (t - change[0]) / change[2]
    return change[1]


def trapezoid(t: float) -> float:
    """A second reference profile: 0 -> 0.8 pu in 0.4 s at 0.2 s, held, -> -0.5 pu at 3 s, back at 5.5 s."""
    points = ((0.0, 0.0), (0.2, 0.0), (0.6, 0.8), (3.0, 0.8), (3.6, -0.5), (5.5, -0.5), (6.0, 0.8))
    times, values = zip(*points)
    return float(np.interp(t, times, values))


def on_off_load(t: float) -> float:
    """A load switched on (0.7 pu) at 1 s, off at 2.5 s, on again (0.4 pu) at 4.5 s."""
    return 0.7 if 1.0 <= t < 2.5 else (0.4 if t >= 4.5 else 0.0)


def staircase(t: float) -> float:
    """A third reference profile: speed steps of different sizes and signs every 1.2 s from 0.1 s."""
    steps = ((0.1, 0.6), (1.3, -0.9), (2.5, 0.3), (3.7, 1.0), (4.9, -0.4), (6.1, 0.8), (7.3, -0.6))
    value = 0.0
    for start, level in steps:
        if t >= start:
            value = level
    return value


def steady_load(t: float) -> float:
    """A load switched on (0.5 pu) at 0.5 s and then held: one step, for the false load steps."""
    return 0.5 if t >= 0.5 else 0.0


def frequent_load(t: float) -> float:
    """A load stepping every 1.1 s from 0.5 s through 0.6, 0.2, 0.5, 0.1 and 0.4 pu: more load
    steps than 1 s windows, each found by the filters and left out of the innovation test."""
    if t < 0.5:
        return 0.0
    return (0.6, 0.2, 0.5, 0.1, 0.4)[int((t - 0.5) // 1.1) % 5]


def irregular_load(t: float) -> float:
    """Load steps at irregular times and of irregular sizes: 0.5 pu at 0.8 s, 0.15 at 2.9 s, 0.6 at
    3.4 s, 0 at 6.1 s, 0.3 at 7.0 s (some at constant speed, some during a ramp)."""
    value = 0.0
    for start, level in ((0.8, 0.5), (2.9, 0.15), (3.4, 0.6), (6.1, 0.0), (7.0, 0.3)):
        if t >= start:
            value = level
    return value


def ramp_load(t: float) -> float:
    """A load that grows slowly: 0 until 1 s, then linearly to 0.6 pu at 7 s (a conveyor filling)."""
    return float(np.interp(t, (1.0, 7.0), (0.0, 0.6)))


PROFILES["trapezoid"] = (trapezoid, on_off_load)
PROFILES["staircase"] = (staircase, on_off_load)
PROFILES["steady"] = (reference, steady_load)  # the brisk reversals over a load that steps once
PROFILES["frequent"] = (reference, frequent_load)  # the brisk reversals over a load stepping every 1.1 s
PROFILES["irregular"] = (trapezoid, irregular_load)  # gentle: the trapezoid's dwells, irregular load steps
PROFILES["ramp"] = (trapezoid, ramp_load)  # gentle: the trapezoid under a slowly growing load
# the drives of the findings' runs whose T2 stays constant (the identification tables' four), as
# (controller, profile): the change test's null (tests/findings/changes.py, its false-alarm test)
CONSTANT_T2_DRIVES = (("state", "reversals"), ("state", "trapezoid"), ("pi", "staircase"), ("pi", "trapezoid"))


@lru_cache(maxsize=32)
def simulate_pi(T2: float, duration: float, noise: float, seed: int = 3,
                profile: str = "trapezoid", Tc: float = TC,
                change: tuple[float, ...] | None = None) -> tuple[DriveData, np.ndarray]:
    """The drive under a PI controller on the *measured* motor speed (noise inside the loop)
    on a named reference and load profile; returns the data and the measured w1.

    A bench drive of another design than the project's state controller: a PI speed controller
    on the motor side, set for the nominal total inertia J = T1 + T2N as a rigid body
    (J s^2 + KP s + KP/TI, natural frequency 15 rad/s, damping 0.8), the torque held over
    each sample, the plant (shaft time constant ``Tc``) integrated by RK45 at rtol 1e-10.
    """
    speed, torque = PROFILES[profile]
    J, omega, xi = T1 + T2N, 15.0, 0.8
    KP, TI = 2 * xi * omega * J, 2 * xi / omega
    rng = np.random.default_rng(seed)
    n = int(round(duration / TS)) + 1
    time = np.arange(n) * TS
    x = np.zeros(3)
    integral = 0.0
    out = np.zeros((n, 5))
    measured = np.zeros(n)
    for k, t in enumerate(time):
        measured[k] = x[0] + rng.normal(0.0, noise)
        error = speed(t) - measured[k]
        demand = KP * (error + integral / TI)
        me = min(max(demand, -3.0), 3.0)
        if me == demand:  # integrate only while unsaturated (clamping anti-windup)
            integral += TS * error
        m_load = torque(t)
        out[k] = (me, x[0], x[1], x[2], m_load)
        if k + 1 < n:
            x = held_step(x, me, m_load, T2_at(T2, change, t), t, Tc)
    return DriveData(time, out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4], T2), measured


def drive(T2: float, duration: float, noise: float, seed: int, controller: str = "state",
          profile: str = "reversals", Tc: float = TC,
          change: tuple[float, ...] | None = None) -> tuple[DriveData, np.ndarray]:
    """The data and the measured w1 of one bench-like run: ``controller`` ``"state"`` (the
    project's state controller on the true states, the noise added afterwards) or ``"pi"``
    (:func:`simulate_pi`, the noise inside the loop), on a named profile, with the true
    shaft time constant ``Tc`` and, with ``change = (time, T2 after)``, a load that changes
    at that time."""
    if controller == "pi":
        return simulate_pi(T2, duration, noise, seed, profile, Tc, change)
    d = simulate(T2, duration, profile=profile, Tc=Tc, change=change)
    return d, d.measured_w1(noise, seed)


def bench_log(T2: float = 3.0 * T2N, duration: float = 8.0, noise: float = 1e-3, seed: int = 21,
              controller: str = "state", profile: str = "reversals", Tc: float = TC,
              change: tuple[float, ...] | None = None):
    """A bench-like log for ``scenarios/identify_recording.yaml`` (:func:`drive`): the true and
    the measured motor speed, under a bench's column names."""
    import pandas as pd

    d, measured = drive(T2, duration, noise, seed, controller, profile, Tc, change)
    log = pd.DataFrame({"t_s": d.time, "torque_ref_pu": d.me, "speed_motor_meas_pu": measured,
                        "speed_motor_pu": d.w1, "speed_load_pu": d.w2, "load_torque_pu": d.mL})
    if change is not None:  # the true T2 of each sample, for scoring
        log["T2_s"] = [T2_at(T2, change, t) for t in d.time]
    return log


if __name__ == "__main__":  # python tests/synthetic.py: regenerate scenarios/data/bench_log.csv
    from pathlib import Path

    target = Path(__file__).resolve().parents[1] / "scenarios" / "data" / "bench_log.csv"
    target.parent.mkdir(exist_ok=True)
    bench_log().to_csv(target, index=False, float_format="%.9g")
    print(f"wrote {target}")
