"""A member the data left behind, its weight held at zero (``estimators.mnekf.LostMembers``).

Eq. (11) with the posterior error rewards a member for being unsure, so a member that
converged to a wrong explanation (on a stiff shaft, a light load with a soft shaft) can lead the
fusion while its innovations are less likely than the others'. Checked here: on a recording of
the independent simulator and one of the bench plant where a member is lost, the fused T2
follows the members the data prefer; numpy and the native kernel hold the same members, the
estimator FMU as the in-process estimator; the run that held one says so and is not trusted.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml

from conftest import ROOT
from cosim.scenario import load_scenario
from estimators import MNEKF, FilterConfig, LostMembers, SecondLayer, measurement_noise_variance
from estimators.native import available as native_available
from numerics import assert_agree, assert_fmu_rounds_like_the_kernel, reference_and_bounds
from scenario_support import cosim, write
import synthetic
from synthetic import T2N, TC

TEMPLATE = ROOT / "scenarios" / "identify_recording.yaml"
TS = 0.005
INITIAL = [6.5 * T2N, 2 * T2N, 0.5 * T2N]


def lost_recording():
    """A PI drive at 0.7 T2N on a shaft 0.6x the assumed (noise seed 6), where the member started
    at 6.5 T2N ends at 0.93 T2 with the largest weight of Eq. (11-13)."""
    return synthetic.drive(0.7 * T2N, 6.0, 1e-3, 6, "pi", "staircase", 0.6 * TC)


def largest_error_from(T2: np.ndarray, truth: float, start: float = 4.0) -> float:
    return float(np.abs(T2[np.arange(len(T2)) * TS >= start] / truth - 1).max())


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_the_fused_T2_follows_the_members_the_data_prefer(backend):
    if backend == "native" and not native_available():
        pytest.skip("the native kernel is not built")
    d, y = lost_recording()
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"))
    runs = {lost: MNEKF(config, INITIAL, layer=SecondLayer(lost_members=lost), backend=backend).run(d.me, y)
            for lost in (None, LostMembers())}
    held, paper = runs[LostMembers()], runs[None]
    truth = 0.7 * T2N
    # the aim: the fused T2 within 2 % from 4 s; Eq. (12-13) as the paper has them miss it
    assert largest_error_from(held.T2, truth) < 0.02
    assert largest_error_from(paper.T2, truth) > 0.02
    # the member held is the one the data left behind, and its weight is zero at the end
    far = int(np.argmax(np.abs(1 / held.members[-1, :, 4] / truth - 1)))
    assert held.weights[-1, far] == 0.0 and paper.weights[-1, far] > 0.2
    assert held.weights[-1].sum() == pytest.approx(1.0, abs=1e-15)
    # Eq. (11)'s accumulated errors are the paper's for every member
    assert np.array_equal(held.scores, paper.scores)


@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_numpy_and_native_hold_the_same_members():
    d, y = lost_recording()
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"))

    def build(backend):
        return MNEKF(config, INITIAL, backend=backend)

    fields = ("x", "T2", "members", "P_diag", "weights", "innovations")
    reference, bounds = reference_and_bounds(lambda u, v: build("numpy").run(u, v), (d.me, y), fields)
    assert (reference.weights == 0).any()  # the rule acts on this recording
    assert_agree(build("native").run(d.me, y), reference, bounds, "lost members")
    online = {b: build(b) for b in ("numpy", "native")}
    for k in range(len(y)):
        for estimator in online.values():
            estimator.step(d.me[k], y[k])
    assert online["native"].held_members() == online["numpy"].held_members() != []


def test_the_setting_is_validated():
    for wrong in ({"window": 0}, {"margin": -1}, {"spread": float("nan")}, {"converged": 1.0}):
        with pytest.raises(Exception, match="lost_members"):
            LostMembers(**wrong)
    with pytest.raises(Exception, match="lost_members"):
        SecondLayer(lost_members="hold")


def test_a_misspelt_setting_is_a_one_line_error(tmp_path):
    completed = cosim("run", TEMPLATE, "--set", "estimators[0].lost_members=keep", "--no-figures",
                      "--out", tmp_path / "run")
    assert completed.returncode == 2
    assert "lost_members" in completed.stderr and "hold" in completed.stderr and "Traceback" not in completed.stderr


def test_the_paper_scenarios_keep_eq_12_13():
    for name in ("test1", "test2", "test3", "test4"):
        scenario, _ = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
        assert all(spec.layer().lost_members is None for spec in scenario.estimators if spec.type == "MNEKF"), name


@pytest.mark.heavy
def test_on_the_bench_a_run_with_a_member_left_behind_is_not_trusted():
    """The bench plant, T1 and Tc identified with T2 under the state controller (T2 2 T2N, motor
    1.15x and shaft 1.6x what the filters assume): one member runs to a soft shaft. Held, the
    fused T2 stays within 2 % from 4 s (not so with Eq. 12-13 as they are); the run names the
    member and is not trusted, the data having admitted another explanation."""
    from bench_runs import T1, Case

    extra = [f"plant.parameters.T1={1.15 * T1}", f"plant.parameters.Tc={1.6 * TC}", "estimators[0].identify=[T1, T2, Tc]"]
    runs = {lost: Case("none", 0, "state", 2.0).run([*extra, f"estimators[0].lost_members={lost}"])
            for lost in ("hold", "off")}
    late = runs["hold"]["time"] >= 4.0
    errors = {lost: float(np.abs(run["T2"][late] / run["truth"][late] - 1).max()) for lost, run in runs.items()}
    assert errors["hold"] < 0.02 < errors["off"]
    verdict = runs["hold"]["identification"]
    assert verdict["T2"]["MNEKF"]["held"] == ["MNEKF.NEKF3"] and not verdict["trusted"]
    assert any("left out of the fused T2" in w for w in verdict["warnings"])


@pytest.mark.heavy
@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_the_estimator_fmu_holds_as_the_in_process_estimator(tmp_path):
    """Bit for bit with the kernel's own flags; within the computation's bound under others."""
    from test_export import Stepper

    document = yaml.safe_load(TEMPLATE.read_text())
    document["estimators"][0].update(identify=["T2", "Tc"], backend="native", changes="off")
    shutil.copytree(ROOT / "scenarios" / "data", tmp_path / "data")
    scenario = write(tmp_path / "lost.yaml", document)
    fmu = tmp_path / "Lost.fmu"
    completed = cosim("export-estimator", scenario, "-o", fmu)
    assert completed.returncode == 0, completed.stderr
    d, y = lost_recording()
    loaded, _ = load_scenario(scenario)
    spec = loaded.estimators[0]
    estimator = spec.build(loaded.step)
    expected = np.zeros((len(y), len(estimator.columns)))
    buffer = np.zeros(len(estimator.columns))
    write_row = estimator.row_writer(buffer)
    for k in range(len(y)):
        write_row(d.me[k], y[k])
        expected[k] = buffer
    weights = [j for j, c in enumerate(estimator.columns) if c.endswith(".weight")]
    assert (expected[:, weights] == 0).any()  # the rule acts on this recording
    stepper = Stepper(fmu, "lost")
    assert {"lost_members.window", "lost_members.margin", "lost_members.spread"} <= set(stepper.refs)
    got = stepper.replay(d.me, y, TS)
    numpy_spec = spec.model_copy(update={"backend": "numpy"})
    assert_fmu_rounds_like_the_kernel(got[:, :expected.shape[1]], expected,
                                      lambda u, v: numpy_spec.build(loaded.step).run(u, v), (d.me, y), stepper.outputs)
