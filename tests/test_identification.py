"""Identification a user can trust on data nobody tuned for.

The recordings are made here by an independent simulator (``synthetic.py``: scipy RK45 at
rtol 1e-10, the torque held over each sample, not our FMU) and replayed through the shipped
template ``scenarios/identify_recording.yaml`` with no change but the file's name: the
default filter settings, ``R: auto``. Where the defaults do not reach what is claimed, the
table of ``tests/findings/identification.py`` says so (the documentation's "Identifying your drive").
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import scipy.io

from conftest import ROOT
from cosim.run import run_scenario
from cosim.scenario import ScenarioError, load_scenario
from estimators import measurement_noise_variance
from scenario_support import write
import synthetic
from synthetic import T2N, simulate
import tiers

TEMPLATE = ROOT / "scenarios" / "identify_recording.yaml"
COLUMNS = {"time": "t_s", "me": "torque_ref_pu", "w1": "speed_motor_pu", "w1_measured": "speed_motor_meas_pu",
           "w2": "speed_load_pu", "mL": "load_torque_pu"}
TRUE_T2 = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.5)  # x T2N
# two bench-like drives with brisk speed changes: (controller, profile, first speed transient in s)
BRISK = {"state controller, reversals": ("state", "reversals", 0.05), "PI on w1, staircase": ("pi", "staircase", 0.1)}


def bench_log(path, T2: float, noise: float = 1e-3, seed: int = 5, duration: float = 8.0, **drive):
    synthetic.bench_log(T2, duration, noise, seed, **drive).to_csv(path, index=False)
    return path


def replay(tmp_path, T2: float, **drive):
    log = bench_log(tmp_path / "log.csv", T2, **drive)
    return run_scenario(TEMPLATE, [f"plant.recording={log}", f"plant.T2={T2}"], out=tmp_path / "run", figures=False)


@pytest.mark.parametrize("drive", BRISK, ids=list(BRISK))
@pytest.mark.parametrize("factor", tiers.axis(TRUE_T2, default=[0.5, 2.0, 6.5]), ids=lambda f: f"T2={f}T2N")
def test_the_template_identifies_T2_on_an_independent_recording(tmp_path, factor, drive):
    controller, profile, first = BRISK[drive]
    T2 = factor * T2N
    result = replay(tmp_path, T2, controller=controller, profile=profile)
    time, fused = result.columns["time"], result.columns["MNEKF.T2"]
    error = np.abs(fused[time >= first + 0.5] / T2 - 1)
    # 2 % is the aim; 5 % is asserted where it is not always reached (the findings table
    # measures 0.4-2.9 %, the most at the ends of the T2 range)
    assert error.max() < 0.05
    assert abs(fused[-1] / T2 - 1) < 0.02
    assert not [p for p in result.problems if "trusted" in p], result.problems
    # the template detects changes of the load: a constant one is never taken for one, nor
    # reported as a small change followed (a re-opening, -1 in the column, may happen: the
    # data then put T2 back within its band)
    assert not (result.columns["MNEKF.change"] > 0).any()
    identification = json.loads((tmp_path / "run" / "run.json").read_text())["identification"]
    assert identification["changes"]["MNEKF"] == [] and "followed" not in identification


@pytest.mark.parametrize("controller", tiers.axis(["state", "pi"], default=["state"]))
def test_on_gentle_ramps_an_identification_is_right_or_says_it_is_uncertain(tmp_path, controller):
    """The trapezoid profile (two gentle ramps, loads switched at constant speed) leaves T2 badly
    determined at light loads (the findings table: up to +10 % at the end). No run may then be
    wrong in silence: the reported two standard deviations cover the final error, and a final
    error above 5 % comes with a warning."""
    for factor in TRUE_T2:
        T2 = factor * T2N
        (tmp_path / f"{factor}").mkdir()
        result = replay(tmp_path / f"{factor}", T2, controller=controller, profile="trapezoid", seed=3)
        status = json.loads((tmp_path / f"{factor}" / "run" / "run.json").read_text())
        final = status["identification"]["T2"]["MNEKF"]
        assert final["T2"] == pytest.approx(result.columns["MNEKF.T2"][-1], rel=1e-12)
        assert abs(final["T2"] - T2) <= 2 * final["T2_std"], (factor, final)
        if abs(final["T2"] / T2 - 1) > 0.05:
            assert not status["identification"]["trusted"] and status["identification"]["warnings"], factor


@pytest.mark.parametrize("std", [1e-4, 1e-3, 1e-2])
def test_R_auto_recovers_the_noise_variance(tmp_path, std):
    for factor, seed in ((0.5, 1), (3.0, 2), (6.5, 3)):
        d = simulate(factor * T2N, 8.0)
        estimate = measurement_noise_variance(d.measured_w1(std, seed))
        assert estimate == pytest.approx(std**2, rel=0.3), factor
    log = bench_log(tmp_path / "log.csv", 2 * T2N, noise=std)
    scenario, _ = load_scenario(TEMPLATE, [f"plant.recording={log}"])
    assert scenario.estimators[0].filter.R == pytest.approx(std**2, rel=0.3)


def test_R_auto_in_a_co_simulation_is_the_declared_noise_and_is_recorded():
    scenario, _ = load_scenario(ROOT / "scenarios" / "test4.yaml", ["noise.std.w1=0.003"])
    assert scenario.estimators[0].filter.R == pytest.approx(0.003**2, rel=1e-12)
    scenario, _ = load_scenario(ROOT / "scenarios" / "test4.yaml", ["noise.std.w1=0"])
    assert scenario.estimators[0].filter.R == 1e-8  # a noise-free co-simulation (documented)


def test_true_and_measured_w1_are_separate_and_no_noise_is_added_on_top(tmp_path):
    log = bench_log(tmp_path / "log.csv", 2 * T2N)
    frame = pd.read_csv(log)
    result = run_scenario(TEMPLATE, [f"plant.recording={log}"], out=tmp_path / "run", figures=False)
    # the estimators saw the recorded measurement, the errors are against the true speed
    assert np.array_equal(result.columns["w1_measured"], frame["speed_motor_meas_pu"].to_numpy())
    assert np.array_equal(result.columns["w1"], frame["speed_motor_pu"].to_numpy())
    w1_error = json.loads((tmp_path / "run" / "metrics.json").read_text())["absolute"]["MNEKF"]["w1"]
    assert w1_error == pytest.approx(np.abs(result.columns["MNEKF.w1"] - frame["speed_motor_pu"]).mean(), rel=1e-9)
    # scenario noise on a recording is refused unless asked for, and added when it is
    with pytest.raises(ScenarioError, match=r"noise\.std\.w1: expected no added noise on a recording.*add_to_recording"):
        load_scenario(TEMPLATE, [f"plant.recording={log}", "noise.std.w1=0.01"])
    noisier = run_scenario(TEMPLATE, [f"plant.recording={log}", "noise.std.w1=0.01", "noise.add_to_recording=true"],
                           out=tmp_path / "noisier", figures=False)
    added = noisier.columns["w1_measured"] - frame["speed_motor_meas_pu"].to_numpy()
    assert added.std() == pytest.approx(0.01, rel=0.1)
    assert noisier.scenario.estimators[0].filter.R == pytest.approx(result.scenario.estimators[0].filter.R + 1e-4)


def test_a_misspelt_column_is_an_error_listing_the_columns(tmp_path):
    log = bench_log(tmp_path / "log.csv", 2 * T2N)
    with pytest.raises(ScenarioError) as info:
        load_scenario(TEMPLATE, [f"plant.recording={log}", "plant.columns.w2=speed_lod_pu"])
    message = str(info.value)
    assert "plant.columns.w2" in message and "'speed_lod_pu'" in message and "speed_load_pu" in message


def test_truth_mL_names_the_recordings_load_column(tmp_path):
    log = bench_log(tmp_path / "log.csv", 2 * T2N)
    spec = {"name": "mL_truth", "step": 0.005, "duration": 2.0,
            "plant": {"recording": str(log), "columns": {k: v for k, v in COLUMNS.items() if k != "mL"}},
            "truth": {"mL": "load_torque_pu"},
            "estimators": [{"name": "NEKF", "type": "NEKF", "initial_T2": "2 T2N"}],
            "outputs": {"figures": False, "formats": ["csv"]}}
    result = run_scenario(write(tmp_path / "s.yaml", spec), out=tmp_path / "run")
    assert np.array_equal(result.columns["mL"], pd.read_csv(log)["load_torque_pu"].to_numpy()[:401])
    spec["truth"] = {"mL": "no_such_column"}
    with pytest.raises(ScenarioError, match=r"'no_such_column' \(role mL\).*load_torque_pu"):
        load_scenario(write(tmp_path / "bad.yaml", spec))


def test_a_recording_without_duration_is_replayed_whole(tmp_path):
    log = bench_log(tmp_path / "log.csv", 2 * T2N, duration=3.0)
    result = run_scenario(TEMPLATE, [f"plant.recording={log}"], out=tmp_path / "run", figures=False)
    assert result.complete and result.samples == 601 and result.scenario.duration == pytest.approx(3.0)


def test_a_controldesk_mat_file_loads(tmp_path):
    """The struct layout ControlDesk writes: X.Data the time, Y(i).Name / Y(i).Data the signals."""
    log = pd.read_csv(bench_log(tmp_path / "log.csv", 2 * T2N, duration=2.0))
    names = {"torque_ref_pu": "Model Root/Drive/torque_ref_pu", "speed_motor_meas_pu": "Model Root/Drive/speed_motor_meas_pu",
             "speed_motor_pu": "Model Root/Plant/speed_motor_pu", "speed_load_pu": "Model Root/Plant/speed_load_pu",
             "load_torque_pu": "Model Root/Plant/load_torque_pu"}
    Y = np.array([(names[c], log[c].to_numpy()) for c in names], dtype=[("Name", object), ("Data", object)])
    X = np.array([("Time", log["t_s"].to_numpy())], dtype=[("Name", object), ("Data", object)])
    scipy.io.savemat(tmp_path / "bench.mat", {"bench": {"X": X, "Y": Y}})
    from_mat = run_scenario(TEMPLATE, [f"plant.recording={tmp_path / 'bench.mat'}", "plant.columns.time=Time"],
                            out=tmp_path / "mat", figures=False)
    from_csv = run_scenario(TEMPLATE, [f"plant.recording={tmp_path / 'log.csv'}"], out=tmp_path / "csv", figures=False)
    for column in ("w1", "w1_measured", "me", "MNEKF.T2"):
        assert np.array_equal(from_mat.columns[column], from_csv.columns[column]), column


def test_the_trust_warning_is_silent_on_the_identify_scenarios(tmp_path):
    for name in ("identify", "identify_recording"):
        result = run_scenario(ROOT / "scenarios" / f"{name}.yaml", out=tmp_path / name, figures=False)
        assert result.complete and not result.problems, (name, result.problems)
        status = json.loads((tmp_path / name / "run.json").read_text())
        assert status["identification"]["trusted"] and status["identification"]["warnings"] == []
        final = status["identification"]["T2"]["MNEKF"]
        assert abs(final["T2"] / (3 * T2N) - 1) < 0.01 and 0 < 2 * final["T2_std"] < 0.10 * final["T2"]


@pytest.mark.parametrize("estimator", [
    {"name": "NEKF", "type": "NEKF", "initial_T2": "1 T2N"},
    {"name": "MNEKF", "type": "MNEKF", "initial_T2": ["6.5 T2N", "2 T2N", "0.5 T2N"]},
], ids=["NEKF", "MNEKF"])
def test_a_run_without_excitation_is_never_trusted(tmp_path, estimator):
    """The drive at rest, no torque: the filters keep their prior on 1/T2, and the run says
    that the data did not determine T2 (whatever the point estimate and its band look like)."""
    from scenario_support import base_scenario, write

    spec = base_scenario(duration=4.0)
    spec["signals"] = {"speed_reference": {"type": "constant", "value": 0.0},
                       "load_torque": {"type": "constant", "value": 0.0}}
    spec["estimators"] = [estimator]
    result = run_scenario(write(tmp_path / "rest.yaml", spec), out=tmp_path / "out", figures=False)
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    assert status["identification"]["trusted"] is False
    assert any(f"{estimator['name']}: the data did not determine T2" in p for p in result.problems), result.problems
