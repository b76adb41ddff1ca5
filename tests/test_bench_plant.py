"""The bench plant (``TwoMassDrive.BenchPlant``, ``fmus/TwoMassBench.fmu``): with every effect off it
is ``TwoMassPlant.fmu``; each effect on changes the run as its equation says; with all of them on
it agrees with an independent integration of its equations.

Tolerances come from the integration: the FMU steps a fixed RK4 of ``internalStepSize`` (0.25 ms,
20 a sample); its error is estimated by stepping the same FMU at half that step (Richardson:
the error of the coarse run is about 16/15 of the two runs' difference, for a fourth-order
method) or, for a linear equation, computed exactly from RK4's growth factor.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import ROOT, T2N
from fmu_support import LoggedFMU, run_drive

BENCH, PLANT = ROOT / "fmus" / "TwoMassBench.fmu", ROOT / "fmus" / "TwoMassPlant.fmu"
TS, T1, TC, H = 0.005, 0.203, 0.0026, 2.5e-4
UNIT_ROUNDOFF = np.finfo(float).eps / 2
W_BASE = 2 * math.pi * 1500 / 60  # the bench's speed_base_rpm default


def stepped(path, time, inputs, outputs, parameters=None):
    fmu = LoggedFMU(path)
    try:
        return run_drive(fmu, time, inputs, outputs, parameters)
    finally:
        fmu.close()


@pytest.fixture(scope="module")
def test4_inputs():
    """The torque and load torque of the paper's test 4 (its closed loop run through the master)."""
    from cosim.studies.sweep import simulate_trajectory

    columns = simulate_trajectory(str(ROOT / "scenarios" / "test4.yaml"), {})
    return columns["time"], columns["me"], columns["mL"]


def test_with_every_effect_off_the_bench_is_the_plant(test4_inputs):
    """Both FMUs integrate the same linear equations (the bench with the shaft's twist as the
    state instead of its torque): the outputs differ by rounding only, at most a few roundings
    a sub-step accumulated over the run's sub-steps (the undamped shaft keeps what it is given)."""
    time, me, mL = test4_inputs
    inputs = {"me": me, "mL": mL}
    parameters = {"T2": 2 * T2N}
    bench = stepped(BENCH, time, inputs, ["w1", "w2", "ms"], parameters)
    plant = stepped(PLANT, time, inputs, ["w1", "w2", "ms"], parameters)
    substeps = (len(time) - 1) * round(TS / H)
    bound = 16 * UNIT_ROUNDOFF * substeps * np.abs(plant).max(axis=0)
    assert np.all(np.abs(bench - plant).max(axis=0) <= bound), (np.abs(bench - plant).max(axis=0), bound)
    assert np.abs(plant[:, 2]).max() > 1.0  # a real run: the shaft torque swings over its rated value


def test_the_current_loop_is_a_first_order_lag():
    """A torque command of 1 from rest: the torque produced follows 1 - exp(-t/Tq). The FMU's RK4
    gives exactly 1 - R^n after n sub-steps (R its growth factor for dy/dt = -y/Tq), which lies
    within |R^n - exp(-n z)| of the exact lag."""
    Tq = 3e-3
    time = np.arange(0, 0.05 + TS / 2, TS)
    got = stepped(BENCH, time, {"me": np.ones(len(time)), "mL": np.zeros(len(time))}, ["meApplied"],
                  {"Tq": Tq})[:, 0]
    z = H / Tq
    R = 1 - z + z**2 / 2 - z**3 / 6 + z**4 / 24
    n = np.round(time / H)
    np.testing.assert_allclose(got, 1 - R**n, rtol=0, atol=64 * UNIT_ROUNDOFF * n.max())
    exact = 1 - np.exp(-time / Tq)
    assert np.abs(got - exact).max() <= np.abs(R**n - np.exp(-n * z)).max() + 1e-12
    assert got[1] == pytest.approx(1 - math.exp(-TS / Tq), abs=1e-5) and got[-1] > 0.99999


def test_friction_decelerates_the_drive_as_its_equation_says():
    """Spun up, then coasting with no torque: the momentum T1 w1 + T2 w2 falls by Fc t + Fv times
    the angle turned (the motor angle phi1 integrates w1), as long as w1 is far above the speed
    over which the Coulomb friction's sign is smoothed. RK4 keeps such linear invariants of its
    stages exactly: a few roundings a sub-step remain."""
    Fc, Fv, T2 = 0.2, 0.05, 2 * T2N
    time = np.arange(0, 3.0 + TS / 2, TS)
    me = np.where(time < 0.5, 1.0, 0.0)
    w1, w2, phi1 = stepped(BENCH, time, {"me": me, "mL": np.zeros(len(time))}, ["w1", "w2", "phi1"],
                           {"Fc": Fc, "Fv": Fv, "T2": T2}).T
    coasting = (time >= 0.5) & (np.minimum.accumulate(np.where(time >= 0.5, w1, np.inf)) > 20e-3)
    k0 = np.flatnonzero(coasting)[0]
    momentum = T1 * w1 + T2 * w2
    expected = momentum[k0] - Fc * (time - time[k0]) - Fv * (phi1 - phi1[k0]) / W_BASE
    assert coasting.sum() > 100 and momentum[coasting][-1] < 0.5 * momentum[k0]  # it really decelerates
    substeps = np.round((time - time[k0]) / H)
    assert np.all(np.abs(momentum - expected)[coasting] <= 64 * UNIT_ROUNDOFF * (substeps[coasting] + 1)
                  + Fc * 2 * math.exp(-2 * 20))  # tanh(w1/wFriction) is 1 within 2 exp(-40) there


def test_the_backlash_is_a_dead_zone_of_the_twist():
    """A small torque from rest through a shaft with a gap: the motor turns freely (w1 = me t / T1,
    no shaft torque, the load still) until the twist reaches the gap, then drives the load."""
    phi_b, me = 0.5, 0.05
    gap = phi_b * TC  # the twist at rated torque is Tc
    reached = math.sqrt(2 * T1 * gap / me)  # twist = me t^2 / (2 T1) in the gap
    time = np.arange(0, 0.4 + TS / 2, TS)
    w1, w2, ms = stepped(BENCH, time, {"me": np.full(len(time), me), "mL": np.zeros(len(time))},
                         ["w1", "w2", "ms"], {"phi_b": phi_b}).T
    free = time < 0.8 * reached  # clear of the dead zone's rounded corner (10 % of the gap)
    assert free.sum() >= 5
    # in the gap the smoothed dead zone transmits at most corner^2 / (8 gap) / Tc
    leak = (0.1 * gap) ** 2 / (8 * 0.2 * gap) / TC
    assert np.abs(ms[free]).max() <= leak
    np.testing.assert_allclose(w1[free], me * time[free] / T1, rtol=0, atol=leak * time[free].max() / T1 + 1e-12)
    assert np.abs(w2[free]).max() <= leak * time[free].max() / (2 * T2N)
    # beyond it the shaft carries torque (and bounces in the gap) and the load follows the motor
    assert ms[time > reached].max() > me
    assert w2[-1] > 0.5 * me * time[-1] / (T1 + T2N)


def test_the_ripple_has_its_period_per_revolution():
    """Coasting at a nearly constant speed, the torque produced carries ripple sin(h phi1): its
    spectrum peaks at h turns of the motor's angle per second."""
    ripple, harmonic = 0.02, 6
    time = np.arange(0, 6.0 + TS / 2, TS)
    me = np.where(time < 0.1, 0.5, 0.0)
    meApplied, w1, phi1 = stepped(BENCH, time, {"me": me, "mL": np.zeros(len(time))}, ["meApplied", "w1", "phi1"],
                                  {"ripple": ripple, "ripple_harmonic": harmonic, "T2": T2N}).T
    np.testing.assert_allclose(meApplied - me, ripple * np.sin(harmonic * phi1), rtol=0, atol=1e-12)
    late = time >= 1.0
    speed = (phi1[late][-1] - phi1[late][0]) / (time[late][-1] - time[late][0])  # rad/s
    spectrum = np.abs(np.fft.rfft((meApplied - me)[late] - (meApplied - me)[late].mean()))
    frequencies = np.fft.rfftfreq(late.sum(), TS)
    assert frequencies[np.argmax(spectrum)] == pytest.approx(harmonic * speed / (2 * math.pi),
                                                             abs=2 * frequencies[1])
    assert speed == pytest.approx(W_BASE * w1[late].mean(), rel=1e-3)


BENCH_EFFECTS = {"Tq": 1e-3, "Fc": 0.02, "Fv": 0.01, "phi_b": 0.05, "ripple": 0.02, "ripple_harmonic": 6}


def bench_rhs(T2, me, mL, p=BENCH_EFFECTS):
    """The bench's equations (``TwoMassDrive.BenchPlant``), written again for scipy."""
    gap = p["phi_b"] * TC
    corner = 0.1 * gap

    def rhs(t, s):
        w1, w2, twist, mq, phi1 = s
        applied = mq + p["ripple"] * math.sin(p["ripple_harmonic"] * phi1)
        friction = p["Fc"] * math.tanh(w1 / 1e-3) + p["Fv"] * w1
        ms = (0.5 * ((twist - gap) + math.sqrt((twist - gap) ** 2 + corner ** 2))
              + 0.5 * ((twist + gap) - math.sqrt((twist + gap) ** 2 + corner ** 2))) / TC
        return [(applied - ms - friction) / T1, (ms - mL) / T2, w1 - w2, (me - mq) / p["Tq"], W_BASE * w1]

    return rhs


def test_with_every_effect_on_the_bench_agrees_with_an_independent_integration():
    """scipy's DOP853 at rtol 1e-11 over the same held inputs (torque reversals and load steps)
    against the FMU; the tolerance is the FMU's own RK4 error (Richardson, from the run at half
    its step), four times over, and scipy's."""
    T2 = 2 * T2N
    time = np.arange(0, 3.0 + TS / 2, TS)
    me = np.where((time % 1.0) < 0.5, 0.8, -0.8)
    mL = np.where(time < 1.5, 0.2, 0.5)
    names = ["w1", "w2", "ms", "phi1"]
    fmu = stepped(BENCH, time, {"me": me, "mL": mL}, names, {**BENCH_EFFECTS, "T2": T2})
    finer = stepped(BENCH, time, {"me": me, "mL": mL}, names, {**BENCH_EFFECTS, "T2": T2, "internalStepSize": H / 2})
    state = np.zeros(5)
    reference = np.zeros((len(time), 4))
    for k in range(len(time)):
        gap = BENCH_EFFECTS["phi_b"] * TC
        twist = state[2]
        reference[k] = (state[0], state[1], (0.5 * ((twist - gap) + math.sqrt((twist - gap) ** 2 + (0.1 * gap) ** 2))
                                             + 0.5 * ((twist + gap) - math.sqrt((twist + gap) ** 2 + (0.1 * gap) ** 2))) / TC,
                        state[4])
        if k + 1 < len(time):
            state = solve_ivp(bench_rhs(T2, me[k], mL[k]), (time[k], time[k + 1]), state, method="DOP853",
                              rtol=1e-11, atol=1e-13).y[:, -1]
    rk4_error = np.abs(fmu - finer).max(axis=0) * 16 / 15
    tolerance = 4 * rk4_error + 1e-8 * np.abs(reference).max(axis=0)
    error = np.abs(fmu - reference).max(axis=0)
    assert np.all(error <= tolerance), (error, tolerance)
    assert np.ptp(reference[:, 2]) > 0.5  # the shaft torque swings through the gap
