"""The load torque nearly constant between steps found in the innovations (``estimators.load_steps``).

On recordings of the independent simulator (``synthetic.py``: loads that step and hold), the
filters of a bank find every load step within the test's window, numpy and the kernel find
the same ones, and the settings are validated.
"""

from __future__ import annotations

import numpy as np
import pytest

from estimators import EstimatorConfigError, FilterConfig, LoadSteps, MNEKF, measurement_noise_variance
from estimators.native import available as native_available
from synthetic import T2N, TC, drive
import tiers

INITIAL_T2 = (6.5 * T2N, 2 * T2N, 0.5 * T2N)


def stepped(estimator: MNEKF, me: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's ``found`` (N, n) of the estimator's load-step test stepped over the
    recording, and whether the test could find a step beginning at that sample (armed, and the
    filter fitted before it)."""
    found, open_ = np.zeros((len(y), estimator.n), bool), np.zeros((len(y), estimator.n), bool)
    window = estimator.config.load_steps.window
    for k in range(len(y)):
        estimator.step(me[k], y[k])
        state = estimator.load_step_state()
        found[k] = state["found"] != 0
        if k + 1 < len(y):  # the hypothesis of a step at k + 1, begun by this sample's prediction
            open_[k + 1] = (state["armed"] != 0) & (state["fitted"][:, (k + 1) % window] != 0)
    return found, open_


def recording(controller: str, T2_factor: float, Tc_factor: float):
    profile = "reversals" if controller == "state" else "staircase"
    return drive(T2_factor * T2N, 8.0, 1e-3, 5, controller, profile, Tc_factor * TC)


def joint_estimator(y, Tc: float = TC, T1: float = 0.203, backend: str = "numpy") -> MNEKF:
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"), Tc=Tc, T1=T1)
    return MNEKF(config, INITIAL_T2, backend=backend)


@pytest.mark.parametrize("controller, T2_factor, Tc_factor", tiers.axis(
    [("state", 1.0, 1.0), ("pi", 1.0, 1.0), ("pi", 2.5, 1.6), ("state", 4.0, 0.6)],
    default=[("state", 1.0, 1.0), ("pi", 2.5, 1.6)]))
def test_every_load_step_is_found_by_every_filter_within_the_window(controller, T2_factor, Tc_factor):
    d, y = recording(controller, T2_factor, Tc_factor)
    estimator = joint_estimator(y)
    found, open_ = stepped(estimator, d.me, y)
    settings = estimator.config.load_steps
    steps = np.flatnonzero(np.diff(d.mL) != 0) + 1  # the first sample of each new load
    assert len(steps) >= 3
    for k in steps:
        # a step shows in w1 only through the shaft: found once its hypothesis is settle samples
        # old and its GLR has grown, within the window of samples the test follows it, by
        # every filter that fitted the data before it (a member still far off does not)
        late = found[k + settings.settle:k + settings.window + 1].any(axis=0)
        assert np.all(late[open_[k]]), f"a load step at {d.time[k]:.3f} s not found by a filter that fitted"
    assert open_[steps[-1]].all(), "by the last step every filter fits"


@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
@pytest.mark.parametrize("controller, T2_factor, Tc_factor", tiers.axis([("state", 4.0, 0.6), ("pi", 1.0, 1.0)],
                                                                         default=[("state", 4.0, 0.6)]))
def test_numpy_and_the_kernel_find_the_same_steps(controller, T2_factor, Tc_factor):
    d, y = recording(controller, T2_factor, Tc_factor)
    runs = {b: stepped(joint_estimator(y, backend=b), d.me, y) for b in ("numpy", "native")}
    # the decisions; the estimates they lead to are bounded from the computation in
    # tests/test_joint_identification.py (numpy and native MNEKF and NEKF, load steps on)
    assert runs["numpy"][0].any()
    assert np.array_equal(runs["numpy"][0], runs["native"][0])
    assert np.array_equal(runs["numpy"][1], runs["native"][1])  # armed and fitted at the same samples


def test_the_settings_are_validated():
    with pytest.raises(EstimatorConfigError, match="settle"):
        LoadSteps(settle=10, window=10)
    with pytest.raises(EstimatorConfigError, match="window"):
        LoadSteps(window=0)
    with pytest.raises(EstimatorConfigError, match="walk"):
        LoadSteps(walk=-1e-5)
    with pytest.raises(EstimatorConfigError, match="load_steps"):
        FilterConfig(load_steps="on")


@pytest.mark.parametrize("controller, T2_factor", tiers.axis([("state", 0.7), ("pi", 0.7), ("state", 4.0), ("pi", 4.0)],
                                                              default=[("state", 0.7), ("pi", 4.0)]))
def test_steps_found_where_the_load_is_held_leave_T2_within_two_percent(controller, T2_factor):
    """Where the load steps once and is then held, the test finds steps that are not there, most
    right after a speed reversal (the table of ``tests/findings/identification.py --steady-load``,
    seeds 5-8). What the docs claim of a joint identification still holds with them, on a seed
    that table does not use: T2 within 2 % from 4 s."""
    d, y = drive(T2_factor * T2N, 8.0, 1e-3, 9, controller, "steady")
    estimator = joint_estimator(y)
    T2 = np.array([estimator.step(d.me[k], y[k]).T2 for k in range(len(y))])
    assert np.abs(T2[d.time >= 4.0] / (T2_factor * T2N) - 1).max() <= 0.02
