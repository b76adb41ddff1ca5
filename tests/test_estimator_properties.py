"""Property tests (hypothesis) and the documented errors of the estimators (acceptance 6)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from estimators import (
    IMM,
    MMAE,
    MNEKF,
    NEKF,
    EstimatorConfigError,
    FilterBank,
    FilterConfig,
    FilterDivergedError,
    Reset,
    SecondLayer,
    initial_states,
)
from synthetic import T2N, simulate


@pytest.mark.heavy
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    discretisation=st.sampled_from(["euler", "substeps", "zoh"]),
    n=st.integers(1, 4),
    amplitude=st.floats(0.1, 3.0),
    noise=st.floats(1e-4, 0.05),
)
def test_covariance_stays_symmetric_positive_definite(seed, discretisation, n, amplitude, noise):
    """Long random excitations (random torque steps, random speed data): P stays finite,
    exactly symmetric and positive definite in every member."""
    rng = np.random.default_rng(seed)
    samples = 1500
    u = np.repeat(rng.uniform(-amplitude, amplitude, samples // 25), 25)
    y = np.cumsum(rng.normal(0, noise, samples)) + rng.normal(0, noise, samples)
    config = FilterConfig(discretisation=discretisation, substeps=4, R=noise**2)
    for backend in ("numpy", "native"):
        estimator = MNEKF(config, rng.uniform(0.5, 6.5, n) * T2N, backend=backend)
        for k in range(samples):
            estimator.step(u[k], y[k])
            if k % 100 == 99:
                P, x = estimator.covariances, estimator.states
                assert np.all(np.isfinite(P))
                assert np.array_equal(P, P.transpose(0, 2, 1))
                assert np.all(np.linalg.eigvalsh(P) > 0)
                lo, hi = config.inv_T2_bounds
                assert np.all((x[:, 4] >= lo) & (x[:, 4] <= hi))


BAD_FILTER_ARGUMENTS = [
    ("Ts", 0.0),
    ("Ts", -0.005),
    ("T1", float("nan")),
    ("Tc", "stiff"),
    ("R", 0.0),
    ("R", -1e-6),
    ("Q", np.diag([1, 1, 1, 1, -1.0])),
    ("Q", np.ones((4, 4))),
    ("Q", [[1, 2, 0, 0, 0], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]]),
    ("P0", np.zeros(5)),
    ("P0", np.diag([1, 1, 1, 1, np.inf])),
    ("discretisation", "rk45"),
    ("substeps", 0),
    ("substeps", 2.5),
    ("inv_T2_bounds", (5.0, 1.0)),
    ("inv_T2_bounds", (0.0, 1.0)),
]


@pytest.mark.parametrize("argument, value", BAD_FILTER_ARGUMENTS)
def test_invalid_filter_configuration_names_the_argument(argument, value):
    with pytest.raises(EstimatorConfigError) as info:
        FilterConfig(**{argument: value})
    assert info.value.argument == argument
    assert str(info.value).startswith(f"{argument}: expected ")


@settings(max_examples=300, deadline=None)
@given(
    argument=st.sampled_from(["T1", "Tc", "Ts", "R", "Q", "P0", "substeps", "inv_T2_bounds", "discretisation"]),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-10, 10),
        st.text(max_size=5),
        st.none(),
        st.lists(st.floats(allow_nan=True), max_size=6),
        st.lists(st.lists(st.floats(-2, 2), min_size=5, max_size=5), min_size=5, max_size=5),
    ),
)
def test_any_filter_argument_is_accepted_or_rejected_with_the_documented_error(argument, value):
    try:
        config = FilterConfig(**{argument: value})
    except EstimatorConfigError as error:
        assert error.argument == argument
        return
    lo, hi = config.inv_T2_bounds
    if not lo <= 1 / T2N <= hi:  # accepted bounds that exclude the start: the filter says so
        with pytest.raises(EstimatorConfigError, match="inside the bounds"):
            NEKF(config, T2N)
        return
    # what was accepted runs, or reports its divergence with the documented error
    try:
        estimate = NEKF(config, T2N).step(0.1, 0.0)
    except FilterDivergedError as error:
        assert error.filter == "NEKF" and error.sample == 0
    else:
        assert np.all(np.isfinite(estimate.x))


@settings(max_examples=200, deadline=None)
@given(
    gamma=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=3)),
    beta=st.floats(allow_nan=True, allow_infinity=True),
    initial=st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
)
def test_any_mnekf_argument_is_accepted_or_rejected_with_the_documented_error(gamma, beta, initial):
    try:
        estimator = MNEKF(FilterConfig(), initial, layer=SecondLayer(gamma=gamma, beta=beta))
    except EstimatorConfigError as error:
        assert error.argument in ("gamma", "beta", "initial_T2")
        return
    estimate = estimator.step(0.0, 0.0)
    assert np.isclose(estimate.weights.sum(), 1.0)


@pytest.mark.parametrize(
    "kwargs, argument",
    [
        ({"gamma": 0.0}, "gamma"),
        ({"beta": -1.0}, "beta"),
        ({"error_source": "innovation"}, "error_source"),
        ({"error_floor": 0.0}, "error_floor"),
        ({"resets": (Reset(1.0, (3,)),)}, "resets.filters"),
        ({"resets": (Reset(-1.0, (1,)),)}, "resets.time"),
        ({"resets": ((1.0, 1),)}, "resets"),
    ],
)
def test_invalid_mnekf_arguments(kwargs, argument):
    layer = {k: v for k, v in kwargs.items() if k in ("gamma", "beta", "error_source", "error_floor")}
    with pytest.raises(EstimatorConfigError) as info:
        if layer:
            SecondLayer(**layer)
        else:
            MNEKF(FilterConfig(), [T2N, 2 * T2N], **kwargs)
    assert info.value.argument == argument
    with pytest.raises(EstimatorConfigError) as info:
        MNEKF(FilterConfig(), [T2N], layer={"gamma": 1.0})  # the layer is a SecondLayer
    assert info.value.argument == "layer"


def test_invalid_initial_T2_and_baseline_arguments():
    for initial in ([], [0.0], [-0.2], [float("nan")], [100.0], "x"):
        with pytest.raises(EstimatorConfigError) as info:
            initial_states(FilterConfig(), initial)
        assert info.value.argument == "initial_T2"
    with pytest.raises(EstimatorConfigError) as info:
        MMAE(FilterConfig(), [T2N, 2 * T2N], weight_floor=0.6)
    assert info.value.argument == "weight_floor"
    for transition in (0.0, 1.5, [[0.5, 0.6], [0.5, 0.5]], np.eye(3), [[-0.1, 1.1], [0.5, 0.5]]):
        with pytest.raises(EstimatorConfigError) as info:
            IMM(FilterConfig(), [T2N, 2 * T2N], transition=transition)
        assert info.value.argument == "transition"
    with pytest.raises(EstimatorConfigError) as info:
        NEKF(FilterConfig())
    assert info.value.argument == "initial_T2"
    with pytest.raises(EstimatorConfigError):
        MNEKF(FilterConfig(), [T2N]).run(np.zeros(10), np.zeros(9))


def test_divergence_names_the_filter_and_the_sample():
    config = FilterConfig()
    estimator = MNEKF(config, [T2N, 2 * T2N, 3 * T2N])
    y = np.zeros(50)
    y[17] = np.nan
    with pytest.raises(FilterDivergedError) as info:
        estimator.run(np.zeros(50), y)
    error = info.value
    assert error.filter == "MNEKF.NEKF1" and error.sample == 17
    assert str(error) == "MNEKF.NEKF1 diverged at sample 17 (t = 0.085 s): state or covariance is not finite"
    assert len(error.partial) == 17  # what was computed before the failure is kept
    # a worker process's error reaches the caller whole (a process pool, a Dask worker pickle it)
    again = pickle.loads(pickle.dumps(error))
    assert (type(again), str(again), again.filter, again.sample, len(again.partial)) == (
        FilterDivergedError, str(error), error.filter, 17, 17)
    config_error = pickle.loads(pickle.dumps(EstimatorConfigError("R", "a positive variance", -1.0)))
    assert (str(config_error), config_error.argument) == ("R: expected a positive variance, got -1.0", "R")

    bank = FilterBank(config, initial_states(config, [T2N, 2 * T2N]))
    bank.P[1] = np.diag([1.0, 1.0, -1.0, 1.0, 1.0])
    with pytest.raises(FilterDivergedError, match=r"NEKF2 diverged at sample 4 .*no longer positive definite"):
        bank.check(4)

    single = NEKF(config, T2N)
    with pytest.raises(FilterDivergedError, match=r"^NEKF diverged at sample 3 "):
        single.run(np.zeros(6), np.array([0, 0, 0, np.inf, 0, 0]))


def test_baselines_share_the_interface_and_keep_their_weights_alive():
    d = simulate(3 * T2N, 4.0)
    y = d.measured_w1(0.002, seed=2)
    config = FilterConfig(discretisation="zoh")
    initial = np.array([6.5, 0.5, 3.5]) * T2N
    for estimator, least_weight in ((MMAE(config, initial), 1e-3 * 0.999), (IMM(config, initial, transition=0.95), 0.0)):
        run = estimator.run(d.me, y)
        assert np.allclose(run.weights.sum(axis=1), 1.0)
        assert np.all(run.weights > 0)
        assert run.weights.min() >= least_weight  # the MMAE's floor, 1e-3 by default
        # both identify T2 on these data
        assert abs(run.T2[d.time > 2].mean() / (3 * T2N) - 1) < 0.05, type(estimator).__name__
        assert run.T2[0] == pytest.approx(np.mean(initial), rel=1e-12)


def test_the_fused_T2_std_bounds_the_weighted_sum_of_members_however_correlated():
    """fused_T2_std is sqrt(a^T C a) for the members' covariance C = diag(s) R diag(s) at full
    correlation (R = 1 1^T: members that saw the same data), and above it for every other
    correlation R (Cauchy-Schwarz): the band is never narrower than the fused estimate's spread."""
    from estimators import fused_T2_std

    rng = np.random.default_rng(4)
    for _ in range(200):
        n = int(rng.integers(1, 7))
        std, weights = rng.uniform(1e-3, 0.1, n), rng.dirichlet(np.ones(n))
        full = np.sqrt(weights @ np.outer(std, std) @ weights)
        assert fused_T2_std(std, weights) == pytest.approx(full, rel=1e-12)
        factor = rng.normal(size=(n, n))
        correlation = factor @ factor.T + 1e-9 * np.eye(n)
        correlation /= np.sqrt(np.outer(np.diag(correlation), np.diag(correlation)))
        spread = np.sqrt(weights @ (correlation * np.outer(std, std)) @ weights)
        assert spread <= fused_T2_std(std, weights) * (1 + 1e-12)
    assert fused_T2_std(std[:1], [1.0]) == std[0]  # one member: its own


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_member_T2_std_is_the_delta_method_on_the_covariance_of_1_over_T2(backend):
    d = simulate(2 * T2N, 2.0)
    y = d.measured_w1(1e-3, 1)
    bank = MNEKF(FilterConfig(), [6.5 * T2N, 2 * T2N, 0.5 * T2N], backend=backend)
    single = NEKF(FilterConfig(), 2 * T2N, backend=backend)
    for estimator in (bank, single):  # a single NEKF is the bank of one
        for k in range(len(y)):
            estimator.step(d.me[k], y[k])
        x, P = estimator.states, estimator.covariances
        std = estimator.member_T2_std()
        # against the spread of T2 = 1/theta for theta ~ N(x[4], P[4, 4]), sampled: the delta
        # method is exact to first order in the relative spread (here a few percent, so the
        # second order is below 0.1 %); 400 000 samples put the sampled std within 0.3 %
        rng = np.random.default_rng(7)
        for i in range(len(x)):
            samples = 1.0 / rng.normal(x[i, 4], np.sqrt(P[i, 4, 4]), 400_000)
            assert std[i] == pytest.approx(samples.std(), rel=0.006), i
        # two seconds of brisk reversals: a few percent, not the prior's hundreds
        assert np.all(std / (1 / x[:, 4]) < 0.05)
