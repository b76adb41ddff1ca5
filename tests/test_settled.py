"""The settledness check of ``cosim.run.trust`` as a rule: where it says "not settled".

A right-model run of the independent simulator (10 s, so that the check's window is the whole
SETTLING_WINDOW; the state controller's reversals; the template's MNEKF) gives the band; its
fused T2 (or T1) is then replaced by trajectories that end at the same value and move over the
window by a chosen multiple of that band, and the check judges them (the members follow the
fused T2, so that nothing else differs).
"""

from __future__ import annotations

import numpy as np
import pytest

from calibration import INITIAL_T2, judged_online
from cosim.run.trust import SETTLING_WINDOW, band_std, identify
from estimators import MNEKF, FilterConfig, measurement_noise_variance
from synthetic import T2N, drive


def right_model_run(identified):
    data, measured = drive(2.3 * T2N, 10.0, 1e-3, 11, "state", "reversals")
    config = FilterConfig(R=measurement_noise_variance(measured), identify=identified)
    estimator = MNEKF(config, [f * T2N for f in INITIAL_T2])
    online = judged_online(estimator, data.time, data.me, measured)
    final = float(online.recorded[-1, online.column[f"{estimator.name}.T2"]])
    std = band_std(estimator.member_T2_std(), list(online.weights.values()))
    return data.time, estimator, online, final, std


def not_settled(time, estimator, online, trajectory, T1=None) -> list[str]:
    """The check's findings on ``trajectory`` as the fused and every member's T2 (and ``T1`` as
    the fused T1, else the run's own)."""
    T2 = {label: trajectory for label in estimator.labels}
    column, name = online.column, estimator.name
    Tc = {name: float(online.recorded[-1, column[f"{name}.Tc"]])} if estimator.joint else None
    if f"{name}.T1" in column:
        T1 = {name: online.recorded[:, column[f"{name}.T1"]] if T1 is None else T1}
    found = identify(time, T2, online.weights, [estimator], Tc, T1).warnings
    return [w for w in found if "has not settled" in w]


def ramp(time, final, move):
    """Constant at ``final * (1 - move)`` until the window, then a straight line to ``final``."""
    start = time[-1] - SETTLING_WINDOW
    return final * (1 - move * (1 - np.clip((time - start) / SETTLING_WINDOW, 0.0, 1.0)))


@pytest.fixture(scope="module")
def joint():
    return right_model_run(("T2", "Tc"))


@pytest.mark.parametrize("share, refused", [(0.0, False), (0.9, False), (1.1, True)])
def test_identifying_the_shaft_T2_is_settled_where_it_moved_less_than_its_band(joint, share, refused):
    """Identifying T2 and Tc: settled where the fused T2 moved by less than its band (2σ) over the
    last window, not settled beyond."""
    time, estimator, online, final, std = joint
    assert not_settled(time, estimator, online, ramp(time, final, 0.0)) == []  # the run itself is judged settled
    found = not_settled(time, estimator, online, ramp(time, final, share * 2 * std / final))
    assert bool(found) == refused, found
    if refused:
        assert "more than its band" in found[0]


def test_identifying_T2_alone_a_trend_beyond_one_sigma_is_not_settled():
    """T2 alone keeps the stricter rule: a straight rise by more than one standard deviation
    (half the band) over the window is a change being followed, not a settled estimate."""
    time, estimator, online, final, std = right_model_run(("T2",))
    assert not_settled(time, estimator, online, ramp(time, final, 0.8 * std / final)) == []
    found = not_settled(time, estimator, online, ramp(time, final, 1.2 * std / final))
    assert found and "more than 1σ" in found[0], found


def test_an_identified_T1_is_settled_where_it_moved_less_than_its_band():
    """Identifying T1 and T2, the motor's T1 is judged by the joint rule: a move of 0.9 of its band
    over the window settled, 1.1 not."""
    time, estimator, online, final, std = right_model_run(("T1", "T2"))
    T2 = online.recorded[:, online.column[f"{estimator.name}.T2"]]
    T1 = float(online.recorded[-1, online.column[f"{estimator.name}.T1"]])
    T1_std = band_std(estimator.member_T1_std(), list(online.weights.values()))
    assert not_settled(time, estimator, online, T2, ramp(time, T1, 0.9 * 2 * T1_std / T1)) == []
    found = not_settled(time, estimator, online, T2, ramp(time, T1, 1.1 * 2 * T1_std / T1))
    assert found and "the motor's T1 has not settled" in found[0], found
