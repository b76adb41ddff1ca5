"""The torque the filters take (:mod:`estimators.inputs`): with a measurement some samples late
(``sensors.<y>.delay``, ``FilterConfig.delay``) the torque of the speed's own sample, with a
current loop (``filter.torque_lag``) the lagged torque's mean over the sample, with an
encoder's speed (``sensors.<y>.encoder``, ``FilterConfig.speed``) the mean of two samples'
torques; in numpy, in the kernel, in the estimator FMU, and on the bench plant."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
import yaml

import synthetic
from bench_runs import CONTROLLERS, T2_RANGE, Case
from conftest import ROOT, T2N
from estimators import MNEKF, ChangeDetection, EstimatorConfigError, FilterConfig, Reset
from estimators.native import available as native_available
from estimators.inputs import applied_torque, torque_state
from estimators.results import ESTIMATE_PARTS
from numerics import assert_agree, assert_fmu_rounds_like_the_kernel, reference_and_bounds
from scenario_support import cosim, write

TEMPLATE = ROOT / "scenarios" / "identify.yaml"
TS = 0.005
MEMBERS = [6.5 * T2N, 2 * T2N, 0.5 * T2N]
BACKENDS = ["numpy", pytest.param("native", marks=pytest.mark.skipif(not native_available(),
                                                                      reason="the native kernel is not built"))]


@pytest.fixture(scope="module")
def drive():
    """A drive at 2 T2N under the PI controller, its w1 measured with white noise."""
    d, y = synthetic.drive(2 * T2N, 4.0, 1e-3, 3, "pi", "staircase")
    return d.me, y


def late(signal: np.ndarray, delay: int) -> np.ndarray:
    """``signal`` ``delay`` samples late, its first value held before (as the sensors make it)."""
    return np.concatenate([np.full(delay, signal[0]), signal[:len(signal) - delay]])


SETUPS = {  # the template's T2-only estimator with change detection; the joint one with its load-step test
    "T2, change detection": dict(config={}, changes=ChangeDetection()),
    "T2 and Tc, load steps": dict(config={"identify": ("T2", "Tc")}, changes=None),
}


@pytest.mark.parametrize("setup", SETUPS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_late_speed_is_paired_with_the_torque_of_its_sample(drive, backend, setup):
    """With a delay d the filters see y(k) with me(k - d): bit for bit the run of the filters
    without a delay on the torque made as late as the speed, in a replay and online."""
    me, w1 = drive
    d = 2
    y = late(w1, d)
    settings = SETUPS[setup]

    def make(delay):
        config = FilterConfig(R=1e-6, delay=delay, **settings["config"])
        return MNEKF(config, MEMBERS, backend=backend, changes=settings["changes"])

    delayed, shifted = make(d).run(me, y), make(0).run(late(me, d), y)
    for part in ESTIMATE_PARTS + ("changes",):
        np.testing.assert_array_equal(getattr(delayed, part), getattr(shifted, part), err_msg=part)
    online = make(d)
    T2 = np.array([online.step(u, v).T2 for u, v in zip(me, y)])
    np.testing.assert_array_equal(T2, delayed.T2)
    assert abs(delayed.T2[-1] / (2 * T2N) - 1) < 0.02  # and it identifies (the synthetic drive is Eq. 4's own)
    unpaired = make(0).run(me, y)  # the power of the check: the same speed with the torque of its own time
    assert not np.array_equal(unpaired.T2, delayed.T2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_averaged_speed_is_paired_with_the_mean_of_two_torques(drive, backend):
    """``speed: averaged`` (an encoder's count difference, the speed's mean over the sample
    before): bit for bit the filters of a sampled speed on the mean of each torque and the
    one before, after the delay."""
    me, w1 = drive
    y = late(w1, 1)

    def make(speed, delay):
        return MNEKF(FilterConfig(R=1e-6, speed=speed, delay=delay), MEMBERS, backend=backend,
                     changes=ChangeDetection())

    shifted = late(me, 1)
    mean = 0.5 * (np.concatenate([shifted[:1], shifted[:-1]]) + shifted)
    averaged, sampled = make("averaged", 1).run(me, y), make("sampled", 0).run(mean, y)
    for part in ESTIMATE_PARTS + ("changes",):
        np.testing.assert_array_equal(getattr(averaged, part), getattr(sampled, part), err_msg=part)
    assert not np.array_equal(averaged.T2, make("sampled", 1).run(me, y).T2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_announced_reset_reaches_the_filters_with_the_measurement(drive, backend):
    me, w1 = drive
    d = 3
    y = late(w1, d)
    delayed = MNEKF(FilterConfig(R=1e-6, delay=d), MEMBERS, backend=backend, resets=[Reset(2.0, (1, 3))]).run(me, y)
    shifted = MNEKF(FilterConfig(R=1e-6), MEMBERS, backend=backend,
                    resets=[Reset(2.0 + d * TS, (1, 3))]).run(late(me, d), y)
    np.testing.assert_array_equal(delayed.T2, shifted.T2)


@pytest.mark.parametrize("delay", [-1, 1.5, True, "2", 1001])
def test_a_delay_that_is_no_whole_number_of_samples_is_refused(delay):
    with pytest.raises(EstimatorConfigError, match="delay"):
        FilterConfig(delay=delay)


@pytest.mark.parametrize("lag", [-1e-3, float("nan"), float("inf"), "1 ms", 0.2])
def test_a_torque_lag_that_is_no_current_loop_is_refused(lag):
    with pytest.raises(EstimatorConfigError, match="torque_lag"):
        FilterConfig(torque_lag=lag)


def test_a_speed_of_no_known_kind_is_refused():
    with pytest.raises(EstimatorConfigError, match="speed.*sampled, averaged"):
        FilterConfig(speed="mean")


def test_the_lagged_torque_is_its_mean_over_each_sample():
    """Against the lag integrated independently: Tq dm/dt = me - m with me held over each
    sample, solved by scipy to 1e-12 and its mean over each sample by the integral of m."""
    from scipy.integrate import solve_ivp

    Tq, N = 0.003, 40
    me = np.random.default_rng(4).uniform(-1, 1, N)
    config = FilterConfig(torque_lag=Tq)
    state = torque_state(config, 1)
    taken = np.array([applied_torque(config, state, k, me[k:k + 1])[0] for k in range(N)])
    m, means = me[0], []
    for k in range(N):  # [m, its integral] over the sample
        sol = solve_ivp(lambda t, z: [(me[k] - z[0]) / Tq, z[0]], (0, TS), [m, 0.0], rtol=1e-12, atol=1e-14)
        m, means = sol.y[0, -1], means + [sol.y[1, -1] / TS]
    np.testing.assert_allclose(taken, means, rtol=0, atol=1e-9)
    assert np.abs(taken - me).max() > 0.1  # far from the command itself


@pytest.mark.parametrize("setup", SETUPS)
def test_native_and_numpy_agree_with_a_delay_and_a_current_loop(drive, setup):
    if not native_available():
        pytest.skip("the native kernel is not built")
    me, w1 = drive
    y = late(w1, 2)
    settings = SETUPS[setup]

    def make(backend):
        config = FilterConfig(R=1e-6, delay=2, torque_lag=0.003, **settings["config"])
        return MNEKF(config, MEMBERS, backend=backend, changes=settings["changes"])

    fields = ("x", "T2", "members", "P_diag", "weights")
    reference, bounds = reference_and_bounds(lambda u, v: make("numpy").run(u, v), (me, y), fields)
    assert_agree(make("native").run(me, y), reference, bounds, setup)


def test_a_torque_later_than_the_speed_is_an_error_at_its_sensor(tmp_path):
    completed = cosim("run", TEMPLATE, "--set", "sensors={me: {delay: 2}, w1: {delay: 1}}", "--out", tmp_path / "run")
    assert completed.returncode == 2 and "Traceback" not in completed.stderr
    assert "sensors.me.delay" in completed.stderr and "1 sample after the speed" in completed.stderr


def test_the_run_reports_the_delay_it_paired_the_data_with(tmp_path):
    from cosim.run import run_scenario

    out = tmp_path / "run"
    run_scenario(TEMPLATE, ["sensors={w1: {delay: 3}, me: {delay: 1}}"], out=out, figures=False)
    estimate = json.loads((out / "run.json").read_text())["identification"]["T2"]["MNEKF"]
    assert estimate["delay_samples"] == 2
    resolved = yaml.safe_load((out / "scenario.resolved.yaml").read_text())
    assert resolved["estimators"][0]["filter"]["delay"] == 2


@pytest.mark.heavy
@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_the_estimator_fmu_with_an_encoder_a_delay_and_a_current_loop_equals_the_in_process_estimator(tmp_path,
                                                                                                      drive):
    """The FMU's state holds the torques of the delay, the current loop's and the last sample's:
    bit for bit the in-process kernel (within the computation's bound under other compiler
    flags)."""
    from cosim.scenario import load_scenario
    from test_export import Stepper
    from test_joint_identification import online_rows

    document = yaml.safe_load(TEMPLATE.read_text())
    document["sensors"] = {"w1": {"delay": 2, "encoder": {"counts_per_rev": 8192, "speed_base_rpm": 1500}}}
    document["estimators"][0]["backend"] = "native"
    document["estimators"][0].setdefault("filter", {})["torque_lag"] = 0.003
    shutil.copytree(ROOT / "scenarios" / "data", tmp_path / "data")
    scenario = write(tmp_path / "late.yaml", document)
    fmu = tmp_path / "Late.fmu"
    completed = cosim("export-estimator", scenario, "-o", fmu)
    assert completed.returncode == 0, completed.stderr
    me, w1 = drive
    y = late(w1, 2)
    loaded, _ = load_scenario(scenario)
    spec = loaded.estimators[0]
    assert spec.filter.delay == 2 and spec.filter.torque_lag == 0.003 and spec.filter.speed == "averaged"
    expected = online_rows(spec.build(loaded.step), me, y)
    stepper = Stepper(fmu, "late")
    assert stepper.get(["torque_lag"]) == [0.003]
    got = stepper.replay(me, y, TS)
    got = got[:, :expected.shape[1]]  # the estimator's columns (the template detects changes: .change last)
    numpy_spec = spec.model_copy(update={"backend": "numpy"})
    assert_fmu_rounds_like_the_kernel(got, expected, lambda u, v: numpy_spec.build(loaded.step).run(u, v), (me, y),
                                      stepper.outputs)


def largest_error_from(run: dict, start: float) -> float:
    after = run["time"] >= start - 1e-9
    return float(np.abs(run["T2"][after] / run["truth"][after] - 1).max())


def white_equivalent(counts: int) -> float:
    """The white speed noise (pu) of the variance the filters take for the bench's encoder of
    ``counts`` per revolution: its 1e-3 pu and the count's quantization q^2/6."""
    quantum = 2 * math.pi / (counts * TS * 2 * math.pi * 1500 / 60)
    return math.sqrt(1e-6 + quantum**2 / 6)


# on the bench: the effect, its size (tests/bench_runs.py), how the filters are told of it, and
# the white speed noise of the same drive without the effect it is compared with
DECLARED = {
    "encoder 8192 counts/rev": ("encoder", 0, [], white_equivalent(8192)),  # the scenario's sensor declares it
    "encoder 2048 counts/rev": ("encoder", 1, [], white_equivalent(2048)),
    "encoder 2048, 1 sample late": ("encoder", 1, ["sensors.w1.delay=1"], white_equivalent(2048)),
    "delay 1 sample": ("delay", 0, [], 1e-3),
    "delay 2 samples": ("delay", 1, [], 1e-3),
    "current loop 1 ms": ("current loop", 0, ["estimators[0].filter.torque_lag=0.001"], 1e-3),
    "current loop 3 ms": ("current loop", 1, ["estimators[0].filter.torque_lag=0.003"], 1e-3),
}
UNDECLARED = ["estimators[0].filter.delay=0", "estimators[0].filter.torque_lag=0", "estimators[0].filter.speed=sampled"]


@pytest.mark.heavy
@pytest.mark.parametrize("effect", DECLARED)
def test_on_the_bench_a_declared_effect_identifies_as_well_as_none(effect):
    """The bench plant with the speed from an encoder, 1 or 2 samples late, or a current loop of
    1 or 3 ms, declared: over the T2 range under both controllers, T2 within 2 % from 4 s to the
    end wherever the same drive without the effect (its speed sampled with white noise of the
    variance the filters take) is, and never more than a tenth worse where it is not (the late
    filters lag their own time by the delay, a few ms of the same convergence; the torques'
    means leave their timing inside the sample), and trusted wherever that drive is (under the
    state controller, which damps the shaft's resonance, the shaft check refuses some of both:
    the data do not rule out a shaft 25 % off)."""
    name, size, told, white = DECLARED[effect]
    trusted = 0
    for controller in CONTROLLERS:
        for T2 in T2_RANGE:
            none = Case("none", 0, controller, T2).run(extra=[f"noise.std={{w1: {white!r}}}"])
            clean = largest_error_from(none, 4.0)
            run = Case(name, size, controller, T2).run(extra=told)
            error = largest_error_from(run, 4.0)
            assert error <= max(0.02, 1.1 * clean), (controller, T2, error, clean)
            if none["identification"]["trusted"]:
                assert run["identification"]["trusted"], (controller, T2, run["identification"]["warnings"])
                trusted += 1
    assert trusted >= len(T2_RANGE)  # not vacuous: every PI run without the effect is trusted, and more


@pytest.mark.heavy
@pytest.mark.parametrize("effect", DECLARED)
def test_on_the_bench_an_undeclared_effect_is_not_trusted_when_wrong(effect):
    """The same runs with the filters told of no encoder, no delay and no current loop: a run
    they trust has its final T2 inside its band."""
    name, size, told, _ = DECLARED[effect]
    sensor = [t for t in told if t.startswith("sensors.")]  # what the bench does, not what the filters are told
    for controller in CONTROLLERS:
        for T2 in T2_RANGE:
            run = Case(name, size, controller, T2).run(extra=[*sensor, *UNDECLARED])
            verdict = run["identification"]
            estimate = verdict["T2"]["MNEKF"]
            assert estimate["delay_samples"] == 0 and estimate["torque_lag_s"] == 0 and estimate["speed"] == "sampled"
            if verdict["trusted"]:
                assert abs(estimate["T2"] - estimate["true_T2"]) <= 2 * estimate["T2_std"], (controller, T2)
