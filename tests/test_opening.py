"""The random walk of 1/T2 opened while a member is young (``estimators.opening``).

Checked here: the prediction adds ``D Q D`` with the ramp the docstring states, counted from the
first sample that informs 1/T2 and started again by a reset; the default applies where T1 or Tc
is identified and not with T2 alone; the band's shaft part subtracts the walk the prediction
added; numpy, the kernel and the estimator FMU open the same walk; bad settings are one-line
errors; and on the bench the opening converges as the walk of 1e-6 did while its final band is
the one of Q's walk.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml

from conftest import ROOT
from cosim.scenario import load_scenario
from estimators import (MNEKF, EstimatorConfigError, FilterBank, FilterConfig, WalkOpening,
                        measurement_noise_variance)
from estimators.config import initial_states
from estimators.native import available as native_available
from estimators.opening import opened_Q
from estimators.reporting import shaft_std
from numerics import assert_agree, assert_fmu_rounds_like_the_kernel, reference_and_bounds
from scenario_support import cosim, write
import synthetic
from synthetic import T2N, TC

TEMPLATE = ROOT / "scenarios" / "identify_recording.yaml"
TS = 0.005
INITIAL = [6.5 * T2N, 2 * T2N, 0.5 * T2N]
THETA = 4  # the index of 1/T2


def recording(seconds: float = 4.0, rest: float = 0.0):
    """A PI drive at 2.5 T2N on a shaft 0.6x the assumed, after ``rest`` seconds at standstill."""
    d, y = synthetic.drive(2.5 * T2N, seconds, 1e-3, 6, "pi", "staircase", 0.6 * TC)
    if rest:
        still = int(round(rest / TS))
        return np.concatenate([np.zeros(still), d.me]), np.concatenate([np.zeros(still), y])
    return d.me, y


def joint_config(y, **settings) -> FilterConfig:
    return FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"), load_steps=None, **settings)


def test_the_prediction_adds_the_opened_walk_from_the_first_informed_sample():
    me, y = recording(seconds=5.0, rest=0.5)
    config = joint_config(y)
    opening = config.opening
    assert opening == WalkOpening() and opening.factor > 1
    N = opening.samples(TS)
    bank = FilterBank(config, initial_states(config, INITIAL))
    P0_theta = config.P0[THETA, THETA]
    started, previous_age = None, bank.age.copy()
    for k in range(len(y)):
        bank.update(y[k])
        posterior = bank.P.copy()
        informed = (previous_age < 0) & (posterior[:, THETA, THETA] < opening.informed * P0_theta)
        bank.predict(me[k])
        age = np.where(informed, 0.0, previous_age)
        ramp = opening.factor - (opening.factor - 1) * (age - N) / N
        g = np.where(age < N, opening.factor, np.maximum(ramp, 1.0))
        np.testing.assert_array_equal(bank.walk, g)
        np.testing.assert_array_equal(bank.age, np.where(age < 0, age, age + 1))
        # the parameters' block of P(k+1|k) - D Q D is the posterior's: their rows of F are unit rows
        added = opened_Q(np.broadcast_to(config.Q, posterior.shape), bank.walk)
        np.testing.assert_allclose((bank.P - added)[:, THETA:, THETA:], posterior[:, THETA:, THETA:],
                                   rtol=1e-12, atol=1e-12 * P0_theta)
        if started is None and (age >= 0).any():
            started = k
        previous_age = bank.age.copy()
    # at standstill nothing informs 1/T2: the clock waited for the drive to move
    assert started is not None and started * TS >= 0.5
    # the walk narrowed to Q's by 2 N samples after (the recording is longer than that)
    assert np.all(bank.walk == 1.0) and len(y) - started > 2 * N
    bank.reset([1])
    assert bank.age[1] == -1.0 and bank.age[0] > 2 * N


def test_the_default_opens_where_T1_or_Tc_is_identified_and_not_with_T2_alone():
    assert FilterConfig().opening is None
    assert FilterConfig(identify=("T2", "Tc")).opening == WalkOpening()
    assert FilterConfig(identify=("T1", "T2")).opening == WalkOpening()
    assert FilterConfig(identify=("T2", "Tc"), opening=None).opening is None
    assert FilterConfig(opening=WalkOpening(seconds=3.0)).opening.seconds == 3.0


def test_without_an_opening_the_walk_is_Qs():
    me, y = recording(seconds=2.0)
    config = joint_config(y, opening=None)
    bank = FilterBank(config, initial_states(config, INITIAL))
    for k in range(len(y)):
        bank.update(y[k])
        before = bank.P.copy()
        bank.predict(me[k])
        np.testing.assert_allclose((bank.P - config.Q)[:, THETA:, THETA:], before[:, THETA:, THETA:], rtol=1e-12,
                                   atol=1e-12 * config.P0[THETA, THETA])
    assert np.all(bank.walk == 1.0)


def test_the_band_is_the_errors_covariance_under_Qs_walk():
    """``P - E`` is what the filter's gains make of the errors where T2 walks as Q says: the
    covariance of the same recursion with Q's walk and the filter's K, propagated alongside; the
    record's ``P_diag`` and ``member_Tc_std`` (the delta method on its posterior) report it."""
    me, y = recording(seconds=3.0)
    config = joint_config(y)
    estimator = MNEKF(config, INITIAL, backend="numpy", changes=None)
    bank = FilterBank(config, initial_states(config, INITIAL))
    B = np.broadcast_to(config.P0, bank.P.shape).copy()
    for k in range(len(y)):
        estimate = estimator.step(me[k], y[k])
        bank.update(y[k])
        A = np.eye(config.states) - bank.K[:, :, None] * np.eye(config.states)[0][None, None, :]
        B = A @ B @ A.transpose(0, 2, 1) + config.R * bank.K[:, :, None] * bank.K[:, None, :]
        x, band = bank.x.copy(), B.copy()
        np.testing.assert_allclose(bank.band(), B, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(estimate.P_diag, np.diagonal(B, axis1=1, axis2=2), rtol=1e-9, atol=1e-15)
        bank.predict(me[k])
        B = bank.F @ B @ bank.F.transpose(0, 2, 1) + config.Q
    assert np.all(bank.walk > 1.0)  # still open at 3 s
    assert np.all(np.diagonal(bank.band(), axis1=1, axis2=2)[:, THETA] < bank.P[:, THETA, THETA])
    expected = shaft_std(config.T1, x[:, THETA:], band[:, THETA:, THETA:])
    np.testing.assert_allclose(estimator.member_Tc_std(), expected, rtol=1e-9)


@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_numpy_and_native_open_the_same_walk():
    me, y = recording(seconds=6.0, rest=0.3)
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"))

    def build(backend):
        return MNEKF(config, INITIAL, backend=backend)

    fields = ("x", "T2", "members", "P_diag", "weights", "innovations")
    reference, bounds = reference_and_bounds(lambda u, v: build("numpy").run(u, v), (me, y), fields)
    assert_agree(build("native").run(me, y), reference, bounds, "opened walk")
    online = {b: build(b) for b in ("numpy", "native")}
    for k in range(len(y) // 2):  # stopped while the walk narrows (ages 400-800)
        for estimator in online.values():
            estimator.step(me[k], y[k])
    ages = {b: (e._native.arrays["age"] if e._native is not None else e._online.bank.age) for b, e in online.items()}
    walks = {b: (e._native.arrays["walk"] if e._native is not None else e._online.bank.walk)
             for b, e in online.items()}
    np.testing.assert_array_equal(ages["native"], ages["numpy"])
    N = config.opening.samples(TS)
    assert np.all((ages["numpy"] > N) & (ages["numpy"] < 2 * N)) and np.all(walks["numpy"] > 1.0)
    np.testing.assert_allclose(walks["native"], walks["numpy"], rtol=4 * np.finfo(float).eps)


def test_the_settings_are_validated():
    for wrong in ({"factor": 1.0}, {"factor": float("nan")}, {"seconds": 0}, {"informed": 1.0}, {"seconds": "x"}):
        with pytest.raises(EstimatorConfigError, match="opening"):
            WalkOpening(**wrong)
    with pytest.raises(EstimatorConfigError, match="opening"):
        FilterConfig(opening="on")


def test_the_scenario_key_walk(tmp_path):
    scenario, _ = load_scenario(TEMPLATE)
    spec = scenario.estimators[0]
    for walk, expected in (("auto", WalkOpening()), ("opening", WalkOpening()), ("constant", None),
                           ({"seconds": 3.5}, WalkOpening(seconds=3.5))):
        changed = spec.filter.model_copy(update={"walk": type(spec.filter).model_validate({"walk": walk}).walk})
        assert changed.config(TS, identify=("T2", "Tc")).opening == expected, walk
    assert spec.filter.config(TS).opening is None  # T2 alone: auto keeps Q's walk
    for wrong, words in (("opned", "'opening'"), ("{second: 2}", "did you mean 'seconds'"), ("{factor: 1}", "factor")):
        completed = cosim("run", TEMPLATE, "--set", f"estimators[0].filter.walk={wrong}", "--no-figures",
                          "--out", tmp_path / "run")
        assert completed.returncode == 2, completed.stderr
        assert "filter.walk" in completed.stderr and words in completed.stderr, completed.stderr
        assert "Traceback" not in completed.stderr and "OpeningSpec" not in completed.stderr


@pytest.mark.heavy
@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_the_estimator_fmu_opens_as_the_in_process_estimator(tmp_path):
    """Bit for bit with the kernel's own flags; within the computation's bound under others."""
    from fmpy.fmi1 import FMICallException
    from test_export import Stepper

    document = yaml.safe_load(TEMPLATE.read_text())
    document["estimators"][0].update(identify=["T2", "Tc"], backend="native", changes="off")
    document["estimators"][0].setdefault("filter", {})["walk"] = {"seconds": 1.5}
    shutil.copytree(ROOT / "scenarios" / "data", tmp_path / "data")
    scenario = write(tmp_path / "opened.yaml", document)
    fmu = tmp_path / "Opened.fmu"
    completed = cosim("export-estimator", scenario, "-o", fmu)
    assert completed.returncode == 0, completed.stderr
    me, y = recording(seconds=3.0)
    loaded, _ = load_scenario(scenario)
    spec = loaded.estimators[0]
    estimator = spec.build(loaded.step)
    assert estimator.config.opening == WalkOpening(seconds=1.5)
    expected = np.zeros((len(y), len(estimator.columns)))
    write_row = estimator.row_writer(buffer := np.zeros(len(estimator.columns)))
    for k in range(len(y)):
        write_row(me[k], y[k])
        expected[k] = buffer
    stepper = Stepper(fmu, "opened")
    assert stepper.get(["opening.factor", "opening.seconds", "opening.informed"]) == [10.0, 1.5, 0.5]
    got = stepper.replay(me, y, TS)
    numpy_spec = spec.model_copy(update={"backend": "numpy"})
    assert_fmu_rounds_like_the_kernel(got[:, :expected.shape[1]], expected,
                                      lambda u, v: numpy_spec.build(loaded.step).run(u, v), (me, y), stepper.outputs)
    log: list[str] = []
    with pytest.raises(FMICallException):
        Stepper(fmu, "bad", {"opening.factor": 1.0}, log=log)
    assert any("opening" in line for line in log), log



def bench_first_convergence(args) -> tuple[float, float]:
    """A bench run identifying T2 and Tc with the template's ``--set`` lines ``settings``: T2's
    worst error from 0.7 s (0.5 s after the first transient) and its final 2 sigma, relative."""
    from bench_runs import Case

    controller, T2, Tc, settings = args
    run = Case("none", 0, controller, T2).run(["estimators[0].identify=[T2, Tc]", f"plant.parameters.Tc={Tc * TC}",
                                                *settings])
    error = run["T2"] / run["truth"] - 1
    estimate = run["identification"]["T2"]["MNEKF"]
    return float(np.abs(error[run["time"] >= 0.7]).max()), 2 * estimate["T2_std"] / estimate["T2"]


@pytest.mark.heavy
def test_on_the_bench_the_opening_converges_as_the_walk_of_1e6_and_ends_with_Qs_band():
    """The bench plant, identify: [T2, Tc], both controllers, T2 0.5-4 T2N, Tc 0.6/1/1.6x the
    assumed (the runs the opening's duration was chosen on: this holds it there). From 0.5 s after
    the first transient T2's worst error is nowhere more than the docs' 0.1 point above the one
    with 1/T2's walk at 1e-6 throughout; at the end of the 8 s the band is Q's walk's: no narrower
    (the opening only adds walk) and, its covariance having had 4 s to relax, within 5 % of it."""
    from concurrent.futures import ProcessPoolExecutor

    from bench_runs import CONTROLLERS
    from calibration import walk_of_inv_T2

    constant = "estimators[0].filter.walk=constant"
    Q = ", ".join(f"{q:g}" for q in walk_of_inv_T2(1e-6, joint=True))
    walks = ([constant, f"estimators[0].filter.Q=[{Q}]"], [constant], [])  # 1/T2 at 1e-6, at Q's 1e-7, the default
    runs = [(c, T2, Tc) for c in CONTROLLERS for T2 in (0.5, 1.0, 1.5, 2.0, 3.0, 4.0) for Tc in (0.6, 1.0, 1.6)]
    with ProcessPoolExecutor(2) as pool:
        cells = np.array(list(pool.map(bench_first_convergence, [(*run, w) for run in runs for w in walks])))
    reference, constant_Q, default = cells.reshape(len(runs), len(walks), 2).transpose(1, 0, 2)
    assert np.all(np.round(100 * default[:, 0], 1) <= np.round(100 * reference[:, 0], 1) + 0.1 + 1e-9)
    ratio = float(np.median(default[:, 1] / constant_Q[:, 1]))
    assert 1.0 <= ratio <= 1.05, ratio
