"""A vendor's SI-unit plant through the drive's base: units converted, inertias as time
constants, the filters' T1/Tc from the plant, the identified load inertia in kg·m²."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ROOT
from cosim.run import run_scenario
from cosim.scenario import ScenarioError

VENDOR = ROOT / "scenarios" / "vendor_si.yaml"
SPEED, TORQUE = 151.8, 3.3


@pytest.mark.parametrize("J2", [0.0089, 0.0331])  # about 1 and 3.7 T2N
def test_vendor_si_identifies_the_load_inertia_and_equals_the_per_unit_plant(tmp_path, J2):
    vendor = run_scenario(VENDOR, [f"plant.parameters.J2={J2}"], out=tmp_path / "vendor", figures=False)
    status = json.loads((tmp_path / "vendor" / "run.json").read_text())
    identified = status["identification"]["T2"]["MNEKF"]["J_load_kg_m2"]
    assert identified == pytest.approx(J2, rel=0.02)
    assert status["identification"]["trusted"]
    T2 = J2 * SPEED / TORQUE
    assert np.all(vendor.columns["T2"] == pytest.approx(T2, rel=1e-12))  # the truth from the inertia
    # the same physics in per unit: our plant FMU with T = J w_N / M_N, Tc = M_N / (c w_N) of the
    # SI model's J1, J2, c gives the same estimates
    T1, Tc = 0.004413 * SPEED / TORQUE, TORQUE / (8.3612 * SPEED)
    per_unit = run_scenario(VENDOR, ["plant.fmu=../fmus/TwoMassPlant.fmu", "plant.base=null", "plant.mechanics={}",
                                     f"components[0].parameters={{T1: {T1!r}, Tc: {Tc!r}}}",
                                     f"plant.parameters={{T1: {T1!r}, T2: {T2!r}, Tc: {Tc!r}}}",
                                     "plant.inputs={me: me, mL: load_torque}", "plant.outputs={w1: w1, w2: w2, ms: ms}",
                                     f"estimators[0].filter={{T1: {T1!r}, Tc: {Tc!r}}}"],
                            out=tmp_path / "pu", figures=False)
    for name in ("w1", "w2", "ms", "me", "MNEKF.T2"):
        assert np.abs(vendor.columns[name] - per_unit.columns[name]).max() <= 1e-6 * max(1, np.abs(per_unit.columns[name]).max()), name


def test_the_filters_take_the_plants_time_constants_and_a_mismatch_is_said(tmp_path):
    derived = run_scenario(VENDOR, ["duration=1.0", "plant.parameters.J1=0.0050"], out=tmp_path / "a", figures=False)
    assert derived.scenario.estimators[0].filter.T1 == pytest.approx(0.0050 * SPEED / TORQUE, rel=1e-12)
    assert not [p for p in derived.problems if "differs from the plant" in p]
    given = run_scenario(VENDOR, ["duration=1.0", "plant.parameters.J1=0.0050", "estimators[0].filter.T1=0.203"],
                         out=tmp_path / "b", figures=False)
    assert any("the filters' T1 = 0.203 s differs from the plant's 0.23 s by -12 %" in p for p in given.problems), given.problems


def test_unit_mistakes_are_errors_at_their_key(tmp_path):
    with pytest.raises(ScenarioError, match=r"plant\.outputs\.w2: unit mismatch: w2 is a speed; 'tauShaft' of "
                                            r"SITwoInertias\.fmu is in N\.m, a torque"):
        run_scenario(VENDOR, ["plant.outputs.w2=tauShaft"], out=tmp_path / "a")
    with pytest.raises(ScenarioError, match=r"plant\.outputs\.w1: w1 <- 'omegaMotor': give either its scale or "
                                            r"plant\.base, not both"):
        run_scenario(VENDOR, ["plant.outputs.w1={source: omegaMotor, scale: 1/151.8}"], out=tmp_path / "b")
    # every SI mapping without the drive's base is a problem; the run names the first as `cosim check` lists them
    with pytest.raises(ScenarioError, match=r"plant\.inputs\.tauMotor: me is per unit; 'tauMotor' of SITwoInertias\.fmu "
                                            r"is in N\.m: give plant\.base \(rated speed and torque\) or the mapping's "
                                            r"scale \(and 4 more: `cosim check .*vendor_si\.yaml` lists them\)"):
        run_scenario(VENDOR, ["plant.base=null", "plant.mechanics={}", "estimators[0].filter={}",
                              "components[0].parameters={}"], out=tmp_path / "c")
    with pytest.raises(ScenarioError, match=r"plant\.mechanics\.T2: SITwoInertias\.fmu has no variable 'J3'"):
        run_scenario(VENDOR, ["plant.mechanics.T2=J3"], out=tmp_path / "d")


def test_the_controller_is_designed_for_the_plants_motor_and_shaft(tmp_path):
    result = run_scenario(VENDOR, ["duration=1.0", "plant.parameters.J1=0.0050", "plant.parameters.c=6.0"],
                          out=tmp_path / "run", figures=False)
    controller = result.scenario.components[0].parameters
    assert controller["T1"] == pytest.approx(0.0050 * SPEED / TORQUE, rel=1e-12)
    assert controller["Tc"] == pytest.approx(TORQUE / (6.0 * SPEED), rel=1e-12)
    with pytest.raises(ScenarioError, match=r"components\[0\]\.parameters: omega0: 'plant' stands for the plant's"):
        run_scenario(VENDOR, ["components[0].parameters.omega0=plant"], out=tmp_path / "bad")
