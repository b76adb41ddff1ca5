"""Identification of T2 on synthetic data (acceptance 5), and the measurement behind the
MNEKF's default ``error_source``.

The data come from ``synthetic.py``: the closed-loop drive with a sampled controller,
integrated by scipy (RK45, rtol 1e-10) at T2 = 3 T2N, speed noise 0.002 pu. The speed
reversals every 1.5 s saturate the torque; a filter that has converged is knocked
out of the 5 % band for a moment by them unless its model of the shaft is accurate.
"""

from __future__ import annotations

import numpy as np
import pytest

from estimators import MNEKF, NEKF, FilterConfig, SecondLayer
from synthetic import T2N, simulate

TRUE_T2 = 3 * T2N
NOISE = 0.002  # the speed noise of the data; the filters' R is its variance


def settling_time(T2: np.ndarray, true: float, tolerance: float = 0.05) -> float:
    """The first time after which the estimate stays within ``tolerance`` of ``true``."""
    outside = np.flatnonzero(np.abs(T2 / true - 1) > tolerance)
    return 0.0 if outside.size == 0 else float(outside[-1] + 1) * 0.005


@pytest.fixture(scope="module")
def data():
    d = simulate(TRUE_T2, 12.0)
    return d, d.measured_w1(NOISE, seed=11)


@pytest.mark.parametrize("discretisation", ["zoh", "substeps"])
def test_accurate_discretisation_converges_within_5_percent(data, discretisation, record_property):
    d, y = data
    config = FilterConfig(discretisation=discretisation, R=NOISE**2)
    nekf = NEKF(config, 0.5 * T2N).run(d.me, y)
    mnekf = MNEKF(config, np.array([6.5, 0.5]) * T2N).run(d.me, y)
    t_nekf = settling_time(nekf.T2, TRUE_T2)
    t_mnekf = settling_time(mnekf.T2, TRUE_T2)
    record_property("settling_time_s", {"NEKF": t_nekf, "MNEKF": t_mnekf})
    print(f"{discretisation}: within 5 % of T2 for good after {t_nekf:.3f} s (NEKF), {t_mnekf:.3f} s (MNEKF)")
    # measured 0.13 s (NEKF) and 0.125 s (MNEKF) with zoh, 0.11 and 0.135 s with substeps (the documentation's
    # "from 0.13 s on"); seeded data, so only rounding moves them: at most 4 samples (20 ms) later
    assert t_nekf <= 0.15 and t_mnekf <= 0.155
    # the steady bias of each discretisation (see the next test), measured +0.13 % and +0.51 %, with a margin of 2x
    assert abs(nekf.T2[d.time > 6].mean() / TRUE_T2 - 1) < {"zoh": 0.003, "substeps": 0.01}[discretisation]


def test_paper_euler_form_is_biased_and_the_bias_is_recorded(data, record_property):
    """The paper's Euler model of the shaft at 5 ms (Ts/Tc = 1.9) against an accurate
    plant: the bias is measured, not hidden, for a filter started at the true T2."""
    d, y = data
    biases = {}
    for discretisation in ("euler", "substeps", "zoh"):
        trajectory = NEKF(FilterConfig(discretisation=discretisation, R=NOISE**2), TRUE_T2).run(d.me, y)
        biases[discretisation] = float(trajectory.T2[d.time > 4].mean() / TRUE_T2 - 1)
    record_property("steady_T2_bias", biases)
    print("steady relative bias of T2:", {k: f"{100 * v:+.2f} %" for k, v in biases.items()})
    # measured +49 %, +0.34 % and +0.02 % (the documentation's figures; +75 %, +0.44 %, +0.08 % with
    # the random walk of 1/T2 at 1e-6, the default before): Euler's bias is tens of percent, the others'
    # asserted with a margin of about 2x
    assert 0.20 < biases["euler"] < 1.0  # far more than "several percent" with this Tc
    assert abs(biases["substeps"]) < 0.01 and abs(biases["zoh"]) < 0.002


@pytest.mark.heavy
def test_posterior_error_source_is_the_better_default(record_property):
    """Mean |T2 - T2_true| over a grid of true T2, member counts and noise seeds."""
    config = FilterConfig(discretisation="zoh")
    errors = {"prior": [], "posterior": []}
    for factor in (0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.5):
        d = simulate(factor * T2N, 8.0)
        u = np.stack([d.me] * 3, axis=1)
        y = np.stack([d.measured_w1(0.002, seed=s) for s in range(3)], axis=1)
        for initial in ([6.5, 0.5], [6.5, 3.5, 0.5], [6.5, 4.5, 2.5, 0.5]):
            for source in errors:
                run = MNEKF(config, np.array(initial) * T2N, layer=SecondLayer(error_source=source)).run(u, y)
                errors[source].append(np.abs(run.T2 - factor * T2N).mean(axis=0) / T2N)
    prior, posterior = (float(np.mean(errors[s])) for s in ("prior", "posterior"))
    record_property("mean_dT2_over_T2N", {"prior": prior, "posterior": posterior})
    print(f"mean dT2/T2N: prior {prior:.4f}, posterior {posterior:.4f}")
    assert MNEKF(config, [T2N]).error_source == "posterior"
    # the documentation: posterior about 2 % smaller (measured 2.6 %: 0.0682 against 0.0700 T2N)
    assert 0.96 <= posterior / prior <= 0.99
