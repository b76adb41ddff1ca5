"""Identification of the motor's T1 with T2 (and the shaft), ``identify: [T1, T2, Tc]``.

The model (``estimators.two_mass_model``): the state ends with ``eta = 1/T1`` and the exact
zero-order hold gains the derivative by it (one sympy derivation in numpy and C). Checked here
against scipy's ``expm`` and finite differences, numpy against the native kernel, the exported
FMU against the in-process estimator, and the template on the bench plant
(``fmus/TwoMassBench.fmu``, an independent model) with a motor and a shaft the filters were not
told about.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml
from scipy.linalg import expm

from conftest import ROOT
from cosim.scenario import load_scenario
from estimators import MNEKF, NEKF, EstimatorConfigError, FilterConfig, Reset, measurement_noise_variance
from estimators.native import available as native_available
from estimators.zoh_closed_form import zoh_blocks_joint_T1, zoh_blocks_T1
from numerics import assert_agree, assert_fmu_rounds_like_the_kernel, estimator_bounds, scale_error
from scenario_support import cosim, write
import synthetic
import tiers
from synthetic import T2N, TC

TEMPLATE = ROOT / "scenarios" / "identify_recording.yaml"
TS = 0.005


def transition(theta: float, eta: float, Tc: float) -> np.ndarray:
    """``expm(M Ts)[:3]`` of the model with ``1/T2 = theta``, ``1/T1 = eta`` and ``Tc``."""
    M = np.zeros((5, 5))
    M[0, 2], M[0, 4], M[1, 2], M[1, 3], M[2, 0], M[2, 1] = -eta, eta, theta, -theta, 1 / Tc, -1 / Tc
    return expm(M * TS)[:3]


def central(f, x: float) -> np.ndarray:
    """The central difference of ``f`` at ``x`` with a step of 1e-5 x: truncation about
    (1e-5)^2 = 1e-10 of the derivative, round-off about 1e-16 / 1e-5."""
    h = 1e-5 * x
    return (f(x + h) - f(x - h)) / (2 * h)


@pytest.mark.parametrize("T1", [0.7 * 0.203, 0.203, 1.5 * 0.203])
@pytest.mark.parametrize("T2, Tc", [(0.5 * T2N, 0.6 * TC), (2 * T2N, TC), (6.5 * T2N, 1.6 * TC)])
def test_the_zoh_blocks_with_T1_are_expm_and_its_derivatives(T1, T2, Tc):
    theta, eta = 1 / T2, 1 / T1
    phi, d_theta, d_eta = zoh_blocks_T1(np.array(theta), np.array(T1), Tc, TS)
    assert np.abs(phi - transition(theta, eta, Tc)).max() <= 1e-13
    for derivative, numeric in ((d_theta, central(lambda v: transition(v, eta, Tc), theta)),
                                (d_eta, central(lambda v: transition(theta, v, Tc), eta))):
        assert np.abs(derivative - numeric).max() <= 1e-8 * np.abs(numeric).max()
    # the joint model's: Tc = (eta + theta)/psi, each derivative with the other two held
    psi = (eta + theta) / Tc
    at = lambda th, ps, et: transition(th, et, (et + th) / ps)  # noqa: E731
    phi, d_theta, d_psi, d_eta = zoh_blocks_joint_T1(np.array(theta), np.array(psi), np.array(T1), TS)
    assert np.abs(phi - at(theta, psi, eta)).max() <= 1e-13
    for derivative, numeric in ((d_theta, central(lambda v: at(v, psi, eta), theta)),
                                (d_psi, central(lambda v: at(theta, v, eta), psi)),
                                (d_eta, central(lambda v: at(theta, psi, v), eta))):
        assert np.abs(derivative - numeric).max() <= 1e-8 * np.abs(numeric).max()


@pytest.mark.parametrize("identify", [("T1", "T2"), ("T1", "T2", "Tc")])
def test_the_transitions_jacobian_with_T1_matches_finite_differences(identify):
    config = FilterConfig(identify=identify)
    model = config.model
    x = np.array([0.3, 0.2, 0.7, 0.4, 1 / 0.5] + [(1 / 0.18 + 2.0) / 0.002] * config.joint + [1 / 0.18])
    _, F = model.transition(x, 1.2)
    numeric = np.empty_like(F)
    for j in range(x.size):
        h = 1e-6 * max(1.0, abs(x[j]))
        e = np.zeros(x.size)
        e[j] = h
        numeric[:, j] = (model.transition(x + e, 1.2)[0] - model.transition(x - e, 1.2)[0]) / (2 * h)
    assert np.allclose(F, numeric, rtol=1e-6, atol=1e-9)


def online_rows(estimator, u, y) -> np.ndarray:
    """The estimator's columns sample by sample, through the row writer the master uses."""
    out = np.zeros((len(y), len(estimator.columns)))
    buffer = np.zeros(len(estimator.columns))
    write_row = estimator.row_writer(buffer)
    for k in range(len(y)):
        write_row(u[k], y[k])
        out[k] = buffer
    return out


@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
@pytest.mark.parametrize("identify", [("T1", "T2"), ("T1", "T2", "Tc")])
@pytest.mark.parametrize("kind", tiers.axis(["MNEKF", "NEKF"], default=["MNEKF"]))
def test_numpy_and_native_agree_with_T1_identified(kind, identify):
    d, y = synthetic.drive(2.5 * T2N, 8.0, 1e-3, 5, "state", "reversals", 0.7 * TC)
    # the filters assume a motor 15 % heavier than the drive's
    config = FilterConfig(T1=1.15 * 0.203, R=measurement_noise_variance(y), identify=identify)
    joint = "Tc" in identify

    def build(backend):
        if kind == "NEKF":
            return NEKF(config, 2 * T2N, backend=backend, initial_Tc=1.2 * TC if joint else None)
        return MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], initial_Tc=[TC, 0.8 * TC, 1.2 * TC] if joint else None,
                     backend=backend, resets=(Reset(4.0, (1, 3)),))

    fields = ("x", "T2", "members", "P_diag", "weights", "innovations")
    reference, bounds, per_column = estimator_bounds(lambda: build("numpy"), (d.me, y), fields)
    assert reference.members.shape[-1] == 5 + joint + 1
    assert_agree(build("native").run(d.me, y), reference, bounds, f"{kind} {identify}")
    estimators = {b: build(b) for b in ("numpy", "native")}
    rows = {b: online_rows(e, d.me, y) for b, e in estimators.items()}
    columns = estimators["native"].columns
    assert f"{kind}.T1" in columns
    for j, column in enumerate(columns):
        assert scale_error(rows["native"][:, j], rows["numpy"][:, j]) <= per_column[column], column
    tolerance = max(bounds["P_diag"], bounds["members"])
    assert estimators["native"].member_T1_std() == pytest.approx(estimators["numpy"].member_T1_std(), rel=tolerance)
    if joint:
        assert estimators["native"].member_Tc_std() == pytest.approx(estimators["numpy"].member_Tc_std(),
                                                                     rel=tolerance)


def test_identify_is_validated_and_ordered():
    assert FilterConfig(identify=["Tc", "T2", "T1"]).identify == ("T1", "T2", "Tc")
    assert FilterConfig(identify=["T1", "T2"]).states == 6
    for wrong in (["T1"], ["T2", "T2"], ["T2", "J"], "T2"):
        with pytest.raises(EstimatorConfigError, match="identify"):
            FilterConfig(identify=wrong)
    with pytest.raises(EstimatorConfigError, match="T1_bounds"):
        FilterConfig(identify=["T1", "T2"], T1_bounds=(0.3, 0.5))
    with pytest.raises(EstimatorConfigError, match="discretisation"):
        FilterConfig(identify=["T1", "T2"], discretisation="euler")
    # the default bounds: half to twice the assumed T1, psi's bounds widened with them
    config = FilterConfig(T1=0.3, identify=["T1", "T2", "Tc"])
    assert config.inv_T1_bounds == pytest.approx((1 / 0.6, 1 / 0.15))
    assert config.psi_bounds[0] == pytest.approx((1 / 0.6 + 0.05) / 0.1)


@pytest.mark.parametrize("change, words", [
    ("estimators[0].identify=[T1]", "expected T2 with any of T1 and Tc"),
    ("estimators[0].identify=[T1, T2, T1]", "each once"),
    ("estimators[0].filter.T1_bounds=[0.3, 0.2]", "T1_bounds"),
])
def test_a_wrong_T1_setting_is_a_one_line_error(tmp_path, change, words):
    extra = [] if "identify" in change else ["--set", "estimators[0].identify=[T1, T2]"]
    completed = cosim("run", TEMPLATE, "--set", change, *extra, "--no-figures", "--out", tmp_path / "run")
    assert completed.returncode == 2
    assert words in completed.stderr and "Traceback" not in completed.stderr


@pytest.mark.heavy
@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_the_estimator_fmu_with_T1_equals_the_in_process_estimator(tmp_path):
    """Bit for bit with the kernel's own flags; within the computation's bound under others."""
    from test_export import Stepper

    document = yaml.safe_load(TEMPLATE.read_text())
    document["estimators"][0].update(identify=["T1", "T2", "Tc"], initial_Tc=[0.002, 0.0026, 0.0032],
                                     backend="native")
    document["estimators"][0].setdefault("filter", {})["T1"] = 0.85 * 0.203
    shutil.copytree(ROOT / "scenarios" / "data", tmp_path / "data")
    scenario = write(tmp_path / "motor.yaml", document)
    fmu = tmp_path / "Motor.fmu"
    completed = cosim("export-estimator", scenario, "-o", fmu)
    assert completed.returncode == 0, completed.stderr
    d, y = synthetic.drive(2.0 * T2N, 8.0, 1e-3, 5, "state", "reversals", 1.4 * TC)
    loaded, _ = load_scenario(scenario)
    spec = loaded.estimators[0]
    expected = online_rows(spec.build(loaded.step), d.me, y)
    stepper = Stepper(fmu, "motor")
    assert {"fused.T1", "NEKF3.T1", "T1_min", "T1_max", "Q[7]"} <= set(stepper.refs)
    got = stepper.replay(d.me, y, TS)
    got = got[:, :expected.shape[1]]
    numpy_spec = spec.model_copy(update={"backend": "numpy"})
    assert_fmu_rounds_like_the_kernel(got, expected, lambda u, v: numpy_spec.build(loaded.step).run(u, v), (d.me, y),
                                      stepper.outputs)
    # as a scenario's estimator (type: FMU) its T1 is recorded and reported
    document["estimators"] = [{"name": "MNEKF", "type": "FMU", "fmu": "Motor.fmu"}]
    completed = cosim("run", write(tmp_path / "fmu.yaml", document), "--no-figures", "--out", tmp_path / "run")
    assert completed.returncode == 0, completed.stderr
    header = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert {"MNEKF.T1", "MNEKF.NEKF2.T1", "MNEKF.Tc"} <= set(header)
    identification = json.loads((tmp_path / "run" / "run.json").read_text())["identification"]
    assert identification["T1"]["MNEKF"]["T1"] > 0


def bench_run(controller: str, T2: float, T1_factor: float, Tc_factor: float, identify: str) -> dict:
    from bench_runs import T1, Case

    return Case("none", 0, controller, T2).run(extra=[f"plant.parameters.T1={T1_factor * T1}",
                                                      f"plant.parameters.Tc={Tc_factor * TC}",
                                                      f"estimators[0].identify={identify}"])


def largest_from(run: dict, key: str, truth, start: float = 6.0) -> float:
    late = run["time"] >= start
    truth = truth[late] if isinstance(truth, np.ndarray) else truth
    return float(np.abs(run[key][late] / truth - 1).max())


# where the profile separates the motor from the shaft: the PI controller's speed steps of
# several sizes over the T2 range, the state controller's reversals at the heavier load (at
# lighter ones it damps the shaft's ringing the separation rests on: the findings table)
SEPARATING = [("PI", T2) for T2 in (0.5, 1.0, 2.0, 4.0)] + [("state", 4.0)]


@pytest.mark.heavy
@pytest.mark.parametrize("controller, T2", SEPARATING)
def test_on_the_bench_T1_T2_and_Tc_are_identified_together(controller, T2):
    """The issue's aim, on the bench plant (an independent model) with a motor 15 % lighter or
    heavier and a shaft 0.6 or 1.6x what the filters assume: T1 and T2 within 2 % and Tc within
    3 % from 6 s, the run trusted and its T2 and T1 inside their bands."""
    from bench_runs import T1, T2N

    for T1_factor in (0.85, 1.15):
        for Tc_factor in (0.6, 1.6):
            run = bench_run(controller, T2, T1_factor, Tc_factor, "[T1, T2, Tc]")
            where = (controller, T2, T1_factor, Tc_factor)
            assert largest_from(run, "T2", run["truth"]) < 0.02, where
            assert largest_from(run, "T1", T1_factor * T1) < 0.02, where
            assert largest_from(run, "Tc", Tc_factor * TC) < 0.03, where
            verdict = run["identification"]
            assert verdict["trusted"], (where, verdict["warnings"])
            for key, estimate in (("T2", verdict["T2"]["MNEKF"]), ("T1", verdict["T1"]["MNEKF"])):
                assert abs(estimate["error_percent"]) / 100 <= 2 * estimate[f"{key}_std"] / estimate[key], (where, key)
            assert verdict["T2"]["MNEKF"]["true_T2"] == pytest.approx(T2 * T2N)


@pytest.mark.heavy
@pytest.mark.parametrize("identify", ["[T1, T2, Tc]", "[T1, T2]"])
@pytest.mark.parametrize("controller", ["state", "PI"])
def test_on_the_bench_a_run_identifying_T1_is_not_trusted_far_off(identify, controller):
    """Over the whole grid, where the data separate the motor from the shaft and where they do
    not: no run ends trusted with T2 or T1 more than 5 % off."""
    for T2 in (0.5, 1.0, 2.0, 4.0):
        for T1_factor in (0.85, 1.15):
            for Tc_factor in ((0.6, 1.6) if "Tc" in identify else (1.0,)):
                verdict = bench_run(controller, T2, T1_factor, Tc_factor, identify)["identification"]
                if verdict["trusted"]:
                    for key in ("T2", "T1"):
                        assert abs(verdict[key]["MNEKF"]["error_percent"]) < 5, (T2, T1_factor, Tc_factor, key)


def test_the_run_reports_T1_with_its_band_and_the_motor_inertia(tmp_path):
    """The summary line, run.json and the report carry the identified T1, its band and, on a drive
    with a base, the motor's inertia J = T1 M_N / w_N."""
    out = tmp_path / "run"
    completed = cosim("run", ROOT / "scenarios" / "bench.yaml", "--set", "estimators[0].identify=[T1, T2, Tc]",
                      "--set", "plant.parameters.T1=0.18", "--set", "plant.base={torque: 100, speed: 157}",
                      "--out", out)
    assert completed.returncode in (0, 1), completed.stderr  # 1: not trusted, which this test does not judge
    motor = json.loads((out / "run.json").read_text())["identification"]["T1"]["MNEKF"]
    assert motor["true_T1"] == pytest.approx(0.18)
    assert motor["J_motor_kg_m2"] == pytest.approx(motor["T1"] * 100 / 157)
    assert motor["J_motor_std_kg_m2"] == pytest.approx(motor["T1_std"] * 100 / 157)
    assert 0 < motor["T1_std"] < 0.05 * motor["T1"]
    assert f"T1 = {motor['T1']:#.4g} s" in completed.stdout and "motor inertia" in completed.stdout
    report = (out / "report.html").read_text()
    assert "<th>T1 [s]</th>" in report and "motor inertia [kg·m²]" in report
