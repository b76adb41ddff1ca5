"""The adaptive drive (the paper's Section 6): the adaptive controller FMU, the loop with the
MNEKF in it, and `cosim adaptive`'s variants."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT, T2N
from cosim.run import run_scenario
from cosim.studies.adaptive import identified_after, run_adaptive
from fmu_support import LoggedFMU

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("adaptive")

SCENARIO = ROOT / "scenarios" / "adaptive.yaml"
CONTROLLER = ROOT / "fmus" / "AdaptiveController.fmu"
T1, TC, OMEGA0, XI = 0.203, 0.0026, 40.0, 0.7
FEEDBACK = ("w1", "w2", "ms", "xI")  # the controller's linear dependence on these, and on mL


def controller_response(fmu: LoggedFMU, T2_hat: float, values: dict[str, float]) -> tuple[float, float, float]:
    """me, der(xI) and T2Design of a fresh instance at the given inputs and integrator state."""
    slave = fmu.slave()
    try:
        slave.setReal([fmu.vr["T2Hat"]], [T2_hat])
        for name, value in values.items():
            slave.setReal([fmu.vr[name]], [value])
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        return tuple(slave.getReal([fmu.vr["me"], fmu.vr["der(xI)"], fmu.vr["T2Design"]]))
    finally:
        slave.freeInstance()


def closed_loop(fmu: LoggedFMU, T2_hat: float, T2_plant: float) -> tuple[np.ndarray, dict]:
    """The linearised loop [w1, w2, ms, xI] of the plant (true T2_plant) under the FMU's
    controller for T2_hat: the controller's gains by differences of its outputs (it is
    linear while unsaturated, so the differences are exact up to rounding)."""
    eps = 1e-3
    gains = {}
    for name in (*FEEDBACK, "mL"):
        plus = controller_response(fmu, T2_hat, {name: eps})
        minus = controller_response(fmu, T2_hat, {name: -eps})
        gains[name] = ((plus[0] - minus[0]) / (2 * eps), (plus[1] - minus[1]) / (2 * eps))
    me = np.array([gains[n][0] for n in FEEDBACK])
    dxI = np.array([gains[n][1] for n in FEEDBACK])
    A = np.array([
        (me - np.array([0, 0, 1, 0])) / T1,
        np.array([0, 0, 1, 0]) / T2_plant,
        np.array([1, -1, 0, 0]) / TC,
        dxI,
    ])
    return A, gains


@pytest.mark.parametrize("factor", [0.5, 2.0, 6.5])
def test_the_T2_input_places_the_closed_loop_poles_for_that_T2(factor):
    """Plant and controller at the same T2: the double pole pair of (s^2 + 2 xi w0 s + w0^2)^2.
    A double pole moves by ~sqrt(eps) for an error eps in A, so the characteristic
    polynomial is compared (relative 1e-6) and the poles to 1e-3 w0."""
    fmu = LoggedFMU(CONTROLLER)
    try:
        A, gains = closed_loop(fmu, factor * T2N, factor * T2N)
        # the load-torque compensation: kL1 = 1 + k1, k1 = -dme/dms
        assert gains["mL"][0] == pytest.approx(1 - gains["ms"][0], rel=1e-9)
        # it does not depend on a nominal design: the loop under the nominal gains is another one
        A_nominal, _ = closed_loop(fmu, T2N, factor * T2N)
    finally:
        fmu.close()
    target = np.poly(np.repeat(np.roots([1.0, 2 * XI * OMEGA0, OMEGA0**2]), 2)).real
    assert np.allclose(np.poly(A), target, rtol=1e-6, atol=0), (np.poly(A), target)
    poles, pair = np.linalg.eigvals(A), np.roots([1.0, 2 * XI * OMEGA0, OMEGA0**2])
    distance = np.abs(poles[:, None] - pair[None, :])
    assert np.all(distance.min(axis=1) <= 1e-3 * OMEGA0), poles
    assert sorted(distance.argmin(axis=1)) == [0, 0, 1, 1]
    if factor != 1.0:
        assert not np.allclose(np.poly(A_nominal), target, rtol=1e-3, atol=0)


def test_an_absurd_T2_input_is_bounded_to_the_design_interval():
    fmu = LoggedFMU(CONTROLLER)
    try:
        state = {"w1": 0.1, "w2": 0.05, "ms": 0.2, "xI": 0.01, "mL": 0.1}
        for absurd, bound in ((1e-6, 0.5), (0.2 * T2N, 0.5), (50 * T2N, 6.5), (1e6, 6.5)):
            me, dxI, design = controller_response(fmu, absurd, state)
            assert design == pytest.approx(bound * T2N, rel=1e-12)
            assert (me, dxI) == controller_response(fmu, bound * T2N, state)[:2]
    finally:
        fmu.close()


def test_the_estimate_reaches_the_controller_one_step_later(tmp_path):
    """The master against fmpy stepped by hand: at t_k the controller gets the estimator's
    outputs of t_k-1 (0 before the first estimate), bit for bit, the plant's T2 event included."""
    result = run_scenario(SCENARIO, ["duration=4.0"], out=tmp_path / "run", figures=False)
    columns = result.columns
    plant_fmu, controller_fmu = LoggedFMU(ROOT / "fmus" / "TwoMassPlant.fmu"), LoggedFMU(CONTROLLER)
    plant, controller = plant_fmu.slave(), controller_fmu.slave()
    p, c = plant_fmu.vr, controller_fmu.vr
    try:
        plant.setReal([p["T2"]], [2 * T2N])
        for slave in (plant, controller):
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
        me, recorded = 0.0, []
        estimate = {f: 0.0 for f in ("w2", "ms", "mL", "T2")}
        for k, t in enumerate(columns["time"]):
            if k == round(3.0 / 0.005):
                plant.setReal([p["T2"]], [4 * T2N])  # the plant's event at 3 s
            plant.setReal([p["me"], p["mL"]], [me, columns["load_torque"][k]])
            w1, w2, ms = plant.getReal([p["w1"], p["w2"], p["ms"]])
            controller.setReal([c["wRef"], c["w1"], c["w2"], c["ms"], c["mL"], c["T2Hat"]],
                               [columns["speed_reference"][k], w1, estimate["w2"], estimate["ms"], estimate["mL"],
                                estimate["T2"]])
            me, design = controller.getReal([c["me"], c["T2Design"]])
            recorded.append((w1, w2, ms, me, design))
            estimate = {f: columns[f"MNEKF.{f}"][k] for f in estimate}  # what reaches the controller at t_k+1
            if k + 1 < len(columns["time"]):
                plant.setReal([p["me"]], [me])
                plant.doStep(float(t), 0.005)
                controller.doStep(float(t), 0.005)
    finally:
        plant.freeInstance()
        controller.freeInstance()
        plant_fmu.close()
        controller_fmu.close()
    recorded = np.array(recorded)
    for i, name in enumerate(("w1", "w2", "ms", "me", "T2_design")):
        assert np.array_equal(recorded[:, i], columns[name]), name


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("adaptive")
    return run_adaptive(SCENARIO, out), out


def test_cosim_adaptive_writes_table8_and_figure8(study):
    summary, out = study
    from matplotlib.image import imread

    image = imread(out / "figure8.png")[..., :3]  # five panels drawn: each fifth of the height has ink
    assert image.shape[0] > 500
    for band in np.array_split(image[int(0.04 * image.shape[0]):], 5):
        assert (band.min(axis=2) < 0.5).mean() > 0.01
    assert json.loads((out / "adaptive.json").read_text()) == json.loads(json.dumps(summary))
    assert set(summary["runs"]) == {"MNEKF", "NEKF1", "NEKF2", "NEKF3", "ideal", "fixed"}
    for name in ("MNEKF", "NEKF1", "NEKF2", "NEKF3", "ideal", "fixed"):
        assert (out / name / "run.json").exists()
    header = (out / "table8.csv").read_text().splitlines()[0]
    assert header.startswith("run,tracking_w1,tracking_w1_percent")
    assert summary["runs"]["MNEKF"]["tracking_w1_percent"] == 100.0


def test_the_MNEKF_loop_identifies_and_tracks_better_than_a_single_NEKF(study):
    summary, _ = study
    runs = summary["runs"]
    mnekf, single, fixed = runs["MNEKF"], runs["NEKF2"], runs["fixed"]
    # the paper: T2 identified about 0.1 s after the onset of the first transient
    after_first, after_change = mnekf["identified_after_s"]
    assert after_first is not None and after_first <= 0.1
    # and again after the known change (NEKF1, NEKF3 reset), before the run ends; the single
    # NEKF started like NEKF2 (never reset) is not within 5 % by then
    assert after_change is not None and single["identified_after_s"][1] is None
    # what docs/paper.md says of the loop, each to the precision it is quoted with (the run is
    # seeded: another machine moves these by rounding, far below the quoted digit): closer to
    # the ideal loop than with the single NEKF, w1 by 1.7 % and w2 by 41 %; the fixed nominal
    # controller 3.8 and 8.4 times as far from the ideal
    assert 100 * (single["tracking_w1"] / mnekf["tracking_w1"] - 1) == pytest.approx(1.7, abs=0.05)
    assert 100 * (single["tracking_w2"] / mnekf["tracking_w2"] - 1) == pytest.approx(41, abs=0.5)
    assert fixed["tracking_w1"] / mnekf["tracking_w1"] == pytest.approx(3.8, abs=0.05)
    assert fixed["tracking_w2"] / mnekf["tracking_w2"] == pytest.approx(8.4, abs=0.05)
    # close to the ideal: the load speed within 1 % of rated speed on average
    assert mnekf["tracking_w2"] < 0.01


@pytest.mark.parametrize("before, after", [(0.5, 2.0), (1.0, 6.5), (6.5, 0.5)])
def test_the_loop_is_stable_over_the_T2_interval(tmp_path, before, after):
    """True T2 at the ends of [0.5, 6.5] T2N and changed across it: every speed plateau is
    reached (within 1 % of rated speed before the next reference change)."""
    result = run_scenario(SCENARIO, [f"plant.parameters.T2={before} T2N", f"plant.events[0].set.T2={after} T2N"],
                          out=tmp_path / "run", figures=False)
    assert result.complete
    time, reference, w2 = result.columns["time"], result.columns["speed_reference"], result.columns["w2"]
    changes = time[np.flatnonzero(np.diff(reference)) + 1]
    for end in [*changes[1:], time[-1]]:
        k = np.searchsorted(time, end - 0.05)
        assert abs(w2[k] - reference[k]) < 0.01, (end, w2[k], reference[k])
    assert np.all(np.abs(result.columns["me"]) <= 3.0)


def test_identified_after_is_the_start_of_the_last_stretch_within_the_band():
    time = np.arange(10) * 0.1
    truth = np.ones(10)
    T2 = np.array([2, 1.01, 2, 1.0, 1.02, 0.99, 1.0, 1.0, 1.04, 1.0])
    assert identified_after(time, T2, truth, 0.0, 1.0) == pytest.approx(0.3)
    assert identified_after(time, np.r_[T2[:-1], 1.2], truth, 0.0, 1.0) is None


def test_the_unannounced_variant_finds_T2_again_after_a_decrease_and_the_loop_keeps_up(tmp_path, capsys):
    """scenarios/adaptive_unannounced.yaml: T2 falls from 4 to 1.5 T2N at 3 s and rises to
    3.5 T2N at 9 s, no resets. With detection the fused T2 is within 5 % of the truth 2.5 s
    after the decrease and stays so until the increase; the loop's load-speed error from the
    decrease on is at most 1.5x the ideal controller's; without detection the loop stays
    further from the ideal run."""
    summary = run_adaptive(ROOT / "scenarios" / "adaptive_unannounced.yaml", tmp_path)
    assert summary["changes_s"] == [3.0, 9.0]
    loop, ideal = (pd.read_csv(tmp_path / run / "timeseries.csv") for run in ("MNEKF", "ideal"))
    time, T2, truth = loop["time"].to_numpy(), loop["MNEKF.T2"].to_numpy(), loop["T2"].to_numpy()
    window = (time >= 3.0 + 2.5) & (time < 9.0)
    assert np.abs(T2[window] / truth[window] - 1).max() <= 0.05
    after = time >= 3.0

    def rms_error(columns):
        return np.sqrt(np.mean((columns["speed_reference"].to_numpy() - columns["w2"].to_numpy())[after] ** 2))

    assert rms_error(loop) <= 1.5 * rms_error(ideal)
    runs = summary["runs"]
    assert runs["MNEKF"]["tracking_w2"] < runs["undetected"]["tracking_w2"]
    changes = json.loads((tmp_path / "MNEKF" / "run.json").read_text())["identification"]["changes"]["MNEKF"]
    assert [c["confirmed"] for c in changes] == [True, True]
    assert 3.0 <= changes[0]["time"] <= 5.5 and 9.0 <= changes[1]["time"] <= 11.5
    # the verdicts: with detection the run is trusted; without, it says why not, and each
    # warning names its variant (both variants' estimators are called MNEKF)
    verdict = {run: json.loads((tmp_path / run / "run.json").read_text())["identification"]
               for run in ("MNEKF", "undetected")}
    assert verdict["MNEKF"]["trusted"] is True and verdict["undetected"]["trusted"] is False
    warned = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning: ")]
    assert all(line.split(": ")[1] in runs for line in warned), warned
    assert any(line.startswith("warning: undetected: MNEKF: ") for line in warned), warned
