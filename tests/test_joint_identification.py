"""Joint identification of the load and the shaft, ``identify: [T2, Tc]``.

The model (``estimators.two_mass_model``): the state gains psi, the squared shaft resonance,
and the exact zero-order hold gains the derivative by it (one sympy derivation in numpy and
C). Checked here against scipy's ``expm``, numpy against the native kernel, the exported FMU
against the in-process estimator, and the template on recordings of shafts the filters were
not told about (the independent simulator ``synthetic.py``).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml
from scipy.linalg import expm

from conftest import ROOT
from cosim.run import run_scenario
from cosim.scenario import load_scenario
from estimators import MNEKF, NEKF, EstimatorConfigError, FilterConfig, Reset, measurement_noise_variance
from estimators.native import available as native_available
from estimators.zoh_closed_form import zoh_blocks_joint
from numerics import assert_agree, assert_fmu_rounds_like_the_kernel, estimator_bounds, scale_error
from scenario_support import cosim, write
import synthetic
import tiers
from synthetic import T2N, TC

TEMPLATE = ROOT / "scenarios" / "identify_recording.yaml"
JOINT = "estimators[0].identify=[T2, Tc]"
T1, TS = 0.203, 0.005


def transition(theta: float, psi: float) -> np.ndarray:
    kappa = psi / (1 / T1 + theta)
    M = np.zeros((5, 5))
    M[0, 2], M[0, 4], M[1, 2], M[1, 3], M[2, 0], M[2, 1] = -1 / T1, 1 / T1, theta, -theta, kappa, -kappa
    return expm(M * TS)[:3]


@pytest.mark.parametrize("T2, Tc", [(0.5 * T2N, 0.6 * TC), (2 * T2N, TC), (6.5 * T2N, 1.6 * TC)])
def test_the_joint_zoh_blocks_are_expm_and_its_derivatives(T2, Tc):
    theta = 1 / T2
    psi = (1 / T1 + theta) / Tc
    phi, d_theta, d_psi = zoh_blocks_joint(np.array(theta), np.array(psi), T1, TS)
    assert np.abs(phi - transition(theta, psi)).max() <= 1e-13
    # central differences: truncation ~ (h/x)^2 = 1e-10 of the derivative, round-off 1e-16 / 1e-5
    for derivative, step in ((d_theta, (1e-5 * theta, 0)), (d_psi, (0, 1e-5 * psi))):
        h = max(step)
        numeric = (transition(theta + step[0], psi + step[1]) - transition(theta - step[0], psi - step[1])) / (2 * h)
        assert np.abs(derivative - numeric).max() <= 1e-8 * np.abs(numeric).max()


def wrong_shaft(T2_factor: float, Tc_factor: float, controller: str = "state", duration: float = 8.0):
    profile = "reversals" if controller == "state" else "staircase"
    return synthetic.drive(T2_factor * T2N, duration, 1e-3, 5, controller, profile, Tc_factor * TC)


@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
@pytest.mark.parametrize("kind", tiers.axis(["MNEKF", "NEKF"], default=["MNEKF"]))
def test_numpy_and_native_agree_on_the_joint_estimator(kind):
    d, y = wrong_shaft(2.5, 0.6)
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"))

    def build(backend):
        if kind == "NEKF":
            return NEKF(config, 2 * T2N, backend=backend, initial_Tc=1.2 * TC)
        return MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], initial_Tc=[TC, 0.8 * TC, 1.2 * TC], backend=backend,
                     resets=(Reset(4.0, (1, 3)),))

    # the bounds from the computation (numerics.py): the first transient of a filter that
    # starts with P0 = 2e6 on psi amplifies a one-ulp change of the data most
    fields = ("x", "T2", "members", "P_diag", "weights", "innovations")
    reference, bounds, per_column = estimator_bounds(lambda: build("numpy"), (d.me, y), fields)
    assert_agree(build("native").run(d.me, y), reference, bounds, f"joint {kind}")
    estimators = {b: build(b) for b in ("numpy", "native")}
    rows = {b: online_rows(e, d.me, y) for b, e in estimators.items()}  # online, through the master's row writer
    columns = estimators["native"].columns
    assert "MNEKF.Tc" in columns or "NEKF.Tc" in columns
    for j, column in enumerate(columns):
        assert scale_error(rows["native"][:, j], rows["numpy"][:, j]) <= per_column[column], column
    assert estimators["native"].member_Tc_std() == pytest.approx(estimators["numpy"].member_Tc_std(),
                                                                 rel=max(bounds["P_diag"], bounds["members"]))


def online_rows(estimator, u, y) -> np.ndarray:
    """The estimator's columns sample by sample, through the row writer the master uses."""
    out = np.zeros((len(y), len(estimator.columns)))
    buffer = np.zeros(len(estimator.columns))
    write_row = estimator.row_writer(buffer)
    for k in range(len(y)):
        write_row(u[k], y[k])
        out[k] = buffer
    return out


def replay(tmp_path, T2_factor: float, Tc_factor: float, controller: str, *changes: str):
    T2 = T2_factor * T2N
    log = tmp_path / "log.csv"
    synthetic.bench_log(T2, 8.0, 1e-3, 5, controller=controller, profile="reversals" if controller == "state"
                        else "staircase", Tc=Tc_factor * TC).to_csv(log, index=False)
    out = tmp_path / "run"
    result = run_scenario(TEMPLATE, [f"plant.recording={log}", f"plant.T2={T2}", *changes], out=out, figures=False)
    return result, json.loads((out / "run.json").read_text())["identification"]


@pytest.mark.parametrize("controller", ["state", "pi"])
@pytest.mark.parametrize("T2_factor, Tc_factor", tiers.axis([(1.0, 0.6), (4.0, 0.6), (1.0, 1.6), (4.0, 1.6), (2.5, 1.0)],
                                                             default=[(1.0, 0.6), (4.0, 1.6)]))
def test_the_template_with_identify_T2_Tc_finds_a_shaft_it_was_not_told(tmp_path, controller, T2_factor, Tc_factor):
    result, identification = replay(tmp_path, T2_factor, Tc_factor, controller, JOINT)
    T2, Tc = T2_factor * T2N, Tc_factor * TC
    time, columns = result.columns["time"], result.columns
    late = time >= 4.0
    # the aims: T2 within 2 % and Tc within 3 % from 4 s (the findings table: 1.2 % and
    # 1.0 % at worst over its 42 recordings; over 20 noise seeds 326 of 360 runs keep T2 within
    # 2 %, so another seed's recording can miss it: --joint-seeds)
    assert np.abs(columns["MNEKF.T2"][late] / T2 - 1).max() < 0.02
    assert np.abs(columns["MNEKF.Tc"][late] / Tc - 1).max() < 0.03
    estimate, shaft = identification["T2"]["MNEKF"], identification["Tc"]["MNEKF"]
    assert abs(estimate["T2"] / T2 - 1) <= 2 * estimate["T2_std"] / estimate["T2"]
    assert abs(shaft["Tc"] / Tc - 1) < 0.03
    assert 0 < shaft["Tc_std"] < 0.02 * shaft["Tc"]
    # the model the filters now have is the drive's: their innovations say so
    assert identification["innovations"]["consistent"] is True


def test_the_same_recording_without_identify_Tc_is_not_trusted(tmp_path):
    """The counterpart: T2 alone on a shaft 40 % stiffer than assumed ends far off and says so."""
    result, identification = replay(tmp_path, 2.5, 0.6, "state")
    assert "Tc" not in identification
    assert identification["innovations"]["consistent"] is False and identification["trusted"] is False
    assert any("identify: [T2, Tc]" in w for w in identification["warnings"])
    # the band rests on the shaft given, and the run says how much T2 depends on it
    estimate = identification["T2"]["MNEKF"]
    assert estimate["given_Tc"] == TC and estimate["T2_per_Tc"] == pytest.approx(1 + estimate["T2"] / T1, rel=1e-12)
    assert f"given Tc = {TC:.4g} s (T2 moves" in result.identified[0]


def frequent_steps(tmp_path, T2_factor: float, controller: str, *changes: str, gain: float = 1.0):
    """The joint template on a recording whose load steps every 1.1 s (more steps than 1 s
    windows: each found and left out of the innovation test), its torque column ``gain`` times
    the torque applied."""
    T2 = T2_factor * T2N
    tmp_path.mkdir(exist_ok=True)
    log = tmp_path / "log.csv"
    frame = synthetic.bench_log(T2, 8.0, 1e-3, 5, controller=controller, profile="frequent")
    frame["torque_ref_pu"] *= gain
    frame.to_csv(log, index=False)
    out = tmp_path / "run"
    run_scenario(TEMPLATE, [f"plant.recording={log}", f"plant.T2={T2}", JOINT, *changes], out=out, figures=False)
    return json.loads((out / "run.json").read_text())["identification"]


def test_with_a_load_step_every_second_the_joint_model_is_still_tested(tmp_path):
    """Each load step found leaves its own samples out of the innovation test, not the windows
    it touches: with a step every 1.1 s the right model is tested and trusted (before, no
    window was left: the joint runs went untested)."""
    right = frequent_steps(tmp_path, 1.0, "state")
    test = right["innovations"]["estimators"]["MNEKF"]
    assert test["consistent"] is True and test["windows"] >= 2 and right["trusted"] is True


@pytest.mark.parametrize("controller", ["state", "pi"])
@pytest.mark.parametrize("T2_factor", [1.0, 3.0])
@pytest.mark.parametrize("wrong", tiers.axis(["T1 x1.05", "T1 x0.95", "gain x1.05", "gain x0.95"],
                                             default=["T1 x1.05", "gain x0.95"]))
def test_with_frequent_load_steps_a_wrong_motor_or_torque_is_said_not_to_fit(tmp_path, controller, T2_factor, wrong):
    """The issue's joint runs trusted without a test: T1 or the torque's gain 5 % off, with the
    load stepping every 1.1 s, under both controllers: the innovation test refuses each, with
    its warning."""
    what, factor = wrong.split(" x")
    changes = [f"estimators[0].filter.T1={float(factor) * T1:.6g}"] if what == "T1" else []
    identification = frequent_steps(tmp_path, T2_factor, controller, *changes,
                                    gain=float(factor) if what == "gain" else 1.0)
    assert identification["innovations"]["estimators"]["MNEKF"]["consistent"] is False
    assert identification["trusted"] is False
    assert any("the filters' model does not fit the data" in w for w in identification["warnings"])


def test_the_summary_and_the_columns_carry_Tc_with_its_band(tmp_path):
    log = tmp_path / "log.csv"
    synthetic.bench_log(3 * T2N, 8.0, 1e-3, 5, Tc=0.8 * TC).to_csv(log, index=False)
    completed = cosim("run", TEMPLATE, "--set", f"plant.recording={log}", "--set", JOINT, "--no-figures",
                      "--out", tmp_path / "run")
    assert completed.returncode == 0, completed.stderr
    line = next(l for l in completed.stdout.splitlines() if l.startswith("MNEKF: T2 ="))
    assert "; Tc = 0.00" in line and "(2σ)" in line.split("Tc =")[1]
    header = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert {"MNEKF.Tc", "MNEKF.NEKF1.Tc", "MNEKF.NEKF3.Tc"} <= set(header)
    assert header.index("MNEKF.Tc") == header.index("MNEKF.T2") + 1
    assert "<th>Tc [s]</th>" in (tmp_path / "run" / "report.html").read_text()


@pytest.mark.parametrize("change, words", [
    ("estimators[0].identify=[Tc]", "expected T2 with any of T1 and Tc"),
    ("estimators[0].filter.Q=[1e-8, 1e-8, 1e-4, 1e-3, 1e-6]", "6 non-negative variances"),
    ("estimators[0].filter.discretisation=euler", "zoh with identify [T2, Tc]"),
    ("estimators[0].initial_Tc=[0.002, 0.003]", "3 shaft time constants"),
])
def test_a_wrong_joint_setting_is_a_one_line_error(tmp_path, change, words):
    changes = [JOINT] if "identify" not in change else []
    completed = cosim("run", TEMPLATE, "--set", change, *sum((["--set", c] for c in changes), []), "--no-figures",
                      "--out", tmp_path / "run")
    assert completed.returncode == 2
    assert words in completed.stderr and "Traceback" not in completed.stderr


def test_an_initial_Tc_without_identify_Tc_is_refused():
    with pytest.raises(EstimatorConfigError, match="initial_Tc"):
        MNEKF(FilterConfig(), [T2N], initial_Tc=[TC])


@pytest.mark.heavy
@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_the_joint_estimator_fmu_equals_the_in_process_estimator(tmp_path):
    """Bit for bit with the kernel's own flags; within the computation's bound under others."""
    from test_export import Stepper

    document = yaml.safe_load(TEMPLATE.read_text())
    document["estimators"][0].update(identify=["T2", "Tc"], initial_Tc=[0.002, 0.0026, 0.0032], backend="native")
    shutil.copytree(ROOT / "scenarios" / "data", tmp_path / "data")
    scenario = write(tmp_path / "joint.yaml", document)
    fmu = tmp_path / "Joint.fmu"
    completed = cosim("export-estimator", scenario, "-o", fmu)
    assert completed.returncode == 0, completed.stderr
    d, y = wrong_shaft(2.0, 1.4)
    loaded, _ = load_scenario(scenario)
    spec = loaded.estimators[0]
    expected = online_rows(spec.build(loaded.step), d.me, y)
    stepper = Stepper(fmu, "joint")
    assert "fused.Tc" in stepper.outputs and "NEKF3.Tc" in stepper.outputs
    got = stepper.replay(d.me, y, TS)
    got = got[:, :expected.shape[1]]  # the estimator's columns (the template detects changes: .change last)
    numpy_spec = spec.model_copy(update={"backend": "numpy"})
    assert_fmu_rounds_like_the_kernel(got, expected, lambda u, v: numpy_spec.build(loaded.step).run(u, v), (d.me, y),
                                      stepper.outputs)
    # and as a scenario's estimator (type: FMU) its Tc is recorded and reported
    document["estimators"] = [{"name": "MNEKF", "type": "FMU", "fmu": "Joint.fmu"}]
    completed = cosim("run", write(tmp_path / "fmu.yaml", document), "--no-figures", "--out", tmp_path / "run")
    assert completed.returncode == 0, completed.stderr
    header = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert "MNEKF.Tc" in header and "MNEKF.NEKF2.Tc" in header
