"""The MNEKF's second layer (Eq. 11-14) and its resets (acceptance 3 and 4)."""

from __future__ import annotations

import numpy as np
import pytest

from estimators import MNEKF, NEKF, FilterConfig, Reset, SecondLayer
from estimators.mnekf import accumulate_errors, leaky_integral_coefficients, weights_from_errors
from numerics import reference_and_bounds, scale_error
from synthetic import T2N, simulate

CONFIG = FilterConfig(R=4e-6)
PAPER_SETS = {
    "test1": ([6.5, 0.5], 3.5),
    "test2": ([6.5, 0.5, 5.0], 4.0),
    "test3": ([6.5, 0.5, 2.0], 3.0),
    "test4": ([6.5, 0.5, 3.5], 3.5),
}


@pytest.fixture(scope="module")
def data():
    d = simulate(3 * T2N, 6.0)
    return d, d.measured_w1(0.002, seed=11)


@pytest.mark.parametrize("test", sorted(PAPER_SETS))
def test_fused_T2_starts_at_the_mean_of_the_initial_set(test, data):
    factors, start = PAPER_SETS[test]
    d, y = data
    estimate = MNEKF(CONFIG, np.array(factors) * T2N).step(d.me[0], y[0])
    # equal weights at t = 0: the weighted sum of T2 (not of 1/T2) is the mean
    assert np.all(estimate.weights == estimate.weights[0])
    assert estimate.T2 / T2N == pytest.approx(start, rel=1e-14)


def test_weights_positive_and_normalised_at_every_step(data):
    d, y = data
    trajectory = MNEKF(CONFIG, np.array([6.5, 0.5, 3.5]) * T2N).run(d.me, y)
    assert np.all(trajectory.weights > 0)
    assert np.allclose(trajectory.weights.sum(axis=1), 1.0, rtol=0, atol=1e-14)
    fused = (trajectory.weights[:, :, None] * trajectory.members).sum(axis=1)
    assert np.allclose(trajectory.x[:, :4], fused[:, :4], rtol=0, atol=1e-13)
    assert np.allclose(trajectory.T2, (trajectory.weights / trajectory.members[:, :, 4]).sum(axis=1))
    # the fused state's fifth entry is 1/T2 of the fused T2 (Eq. 14 fuses T2, not 1/T2)
    assert np.array_equal(trajectory.x[:, 4], 1.0 / trajectory.T2)


def test_the_fusion_is_eq_11_to_14_on_members_run_as_separate_filters(data):
    """Three single NEKFs run on their own, their errors weighed by Eq. (11)-(13) and fused by
    Eq. (14) here, by hand: the MNEKF's weights and fused T2 (bounds from the computation)."""
    d, y = data
    initial = np.array([6.5, 0.5, 3.5]) * T2N
    members = [NEKF(CONFIG, T2, backend="numpy").run(d.me, y) for T2 in initial]
    layer = SecondLayer()
    decay, gain = leaky_integral_coefficients(layer.gamma, layer.beta, CONFIG.Ts)
    scores, weights = np.zeros(len(initial)), []
    for k in range(len(y)):
        errors = np.array([y[k] - member.x[k, 0] for member in members])  # the posterior error (the default)
        scores = decay * scores + gain * np.abs(errors)
        inverse = 1.0 / (scores + layer.error_floor)
        weights.append(inverse / inverse.sum())
    weights = np.array(weights)
    T2 = (weights * np.stack([member.T2 for member in members], axis=1)).sum(axis=1)
    fused, bounds = reference_and_bounds(lambda u, z: MNEKF(CONFIG, initial, backend="numpy").run(u, z), (d.me, y),
                                         ("weights", "T2"))
    assert scale_error(fused.weights, weights) <= bounds["weights"]
    assert scale_error(fused.T2, T2) <= bounds["T2"]
    # the comparison tells Eq. 11-13 from equal weights: the plain mean of the members is far outside the bound
    assert scale_error(fused.T2, np.stack([m.T2 for m in members], axis=1).mean(axis=1)) > 100 * bounds["T2"]


def test_equal_filters_keep_equal_weights(data):
    d, y = data
    trajectory = MNEKF(CONFIG, np.array([2.0, 2.0, 5.0]) * T2N).run(d.me, y)
    assert np.array_equal(trajectory.members[:, 0], trajectory.members[:, 1])
    assert np.array_equal(trajectory.weights[:, 0], trajectory.weights[:, 1])
    # and not because the weights stay put: the third member's differs after the first sample
    assert np.all(trajectory.weights[1:, 0] != trajectory.weights[1:, 2])


def test_filter_with_smaller_error_gains_weight(data):
    """Started at the true T2, a member makes smaller errors than one started far away
    and its weight grows above 1/2."""
    d, y = data
    # settings under which the far member's transient lasts (P0 of 1 on 1/T2: its start is
    # 4 standard deviations off), so that the weighting has something to show
    config = FilterConfig(R=4e-6, discretisation="zoh", Q=np.diag([1e-6, 1e-6, 1e-4, 1e-3, 1e-5]), P0=np.eye(5))
    trajectory = MNEKF(config, np.array([3.0, 0.5]) * T2N).run(d.me, y)
    scores, weights = trajectory.scores, trajectory.weights
    # wherever a member's accumulated error is the smaller one, its weight is the larger
    smaller = scores[:, 0] < scores[:, 1]
    assert np.all(weights[smaller, 0] >= 0.5) and np.all(weights[~smaller, 0] <= 0.5)
    # and during the far member's transient (until its T2 stays within 5 % for good) the near
    # member takes the lead: it ends the transient ahead, having weighed clearly more
    far_error = np.abs(trajectory.member_T2[:, 1] / (3.0 * T2N) - 1)
    settled = int(np.flatnonzero(far_error > 0.05)[-1]) + 1
    assert settled > 20  # a real transient, not a few samples
    assert smaller[settled - 1] and weights[:settled, 0].max() > 0.7


def test_gamma_scales_the_accumulated_error():
    decay, gain = leaky_integral_coefficients(1e5, 10.0, 0.005)
    decay2, gain2 = leaky_integral_coefficients(2e5, 10.0, 0.005)
    assert decay == decay2 and gain2 == pytest.approx(2 * gain)
    scores = accumulate_errors(np.zeros(2), np.array([0.01, -0.02]), decay, gain)
    assert np.allclose(scores, gain * np.array([0.01, 0.02]))
    # the weights do not depend on gamma's scale once the errors dominate the floor
    assert np.allclose(weights_from_errors(scores, 1e-12), weights_from_errors(2 * scores, 1e-12))
    assert weights_from_errors(scores, 1e-12) == pytest.approx([2 / 3, 1 / 3])


@pytest.mark.parametrize("beta", [2.0, 10.0, 40.0])
def test_forgetting_fades_old_errors_with_time_constant_one_over_beta(beta):
    Ts = 0.005
    decay, gain = leaky_integral_coefficients(1e5, beta, Ts)
    scores = np.array([1.0])
    samples = int(round(1 / beta / Ts))
    for _ in range(samples):
        scores = accumulate_errors(scores, np.zeros(1), decay, gain)
    assert scores[0] == pytest.approx(np.exp(-samples * Ts * beta), rel=1e-12)
    assert scores[0] == pytest.approx(np.exp(-1.0), rel=0.01)
    # a constant error converges to gamma*|e|/beta, the sliding-window sum
    for _ in range(int(20 / beta / Ts)):
        scores = accumulate_errors(scores, np.array([1e-3]), decay, gain)
    assert scores[0] == pytest.approx(1e5 * 1e-3 / beta, rel=1e-6)


def test_without_forgetting_errors_add_up():
    decay, gain = leaky_integral_coefficients(1e5, 0.0, 0.005)
    assert decay == 1.0 and gain == pytest.approx(1e5 * 0.005)
    scores = np.zeros(1)
    for _ in range(100):
        scores = accumulate_errors(scores, np.array([1e-3]), decay, gain)
    assert scores[0] == pytest.approx(100 * 0.005 * 1e5 * 1e-3)


def test_no_division_by_zero_when_all_errors_vanish():
    weights = weights_from_errors(np.zeros((2, 3)), 1e-12)
    assert np.array_equal(weights, np.full((2, 3), 1 / 3))


def test_reset_puts_members_back_to_their_initial_parameter(data):
    d, y = data
    resets = (Reset(time=3.0, filters=(1, 3)),)
    trajectory = MNEKF(CONFIG, np.array([5.0, 3.0, 1.0]) * T2N, resets=resets).run(d.me, y)
    free = MNEKF(CONFIG, np.array([5.0, 3.0, 1.0]) * T2N).run(d.me, y)
    k = int(round(3.0 / 0.005))
    assert np.array_equal(trajectory.members[:k], free.members[:k])
    # the reset happens before the update of sample k; one update moves 1/T2 only a little
    before = trajectory.members[k - 1, :, 4]
    initial = 1 / (np.array([5.0, 3.0, 1.0]) * T2N)
    for i in (0, 2):
        assert abs(trajectory.members[k, i, 4] - initial[i]) < abs(before[i] - initial[i])
        # P was put back to P0: the updated covariance equals a fresh filter's at sample 0
        assert np.array_equal(trajectory.P_diag[k, i], trajectory.P_diag[0, i])
    assert np.array_equal(trajectory.members[k:, 1], free.members[k:, 1])


def test_prior_and_posterior_error_sources_differ_in_the_second_layer_only(data):
    d, y = data
    prior = MNEKF(CONFIG, np.array([6.5, 0.5]) * T2N, layer=SecondLayer(error_source="prior")).run(d.me, y)
    posterior = MNEKF(CONFIG, np.array([6.5, 0.5]) * T2N, layer=SecondLayer(error_source="posterior")).run(d.me, y)
    assert np.array_equal(prior.members, posterior.members)  # the first layer is the same
    assert np.abs(prior.weights - posterior.weights).max() > 0.05
