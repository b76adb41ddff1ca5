"""A system of two FMUs on the bus: the controller FMU and the plant FMU (the shape of a
controller coupled with a vendor's plant), stepped in the documented order."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROOT
from cosim.run import run_scenario
from fmu_support import LoggedFMU
from scenario_support import cosim


def initialised(fmu, parameters=None):
    slave = fmu.slave()
    for name, value in (parameters or {}).items():
        slave.setReal([fmu.vr[name]], [value])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave


def test_controller_and_plant_fmus_are_coupled_as_documented(tmp_path):
    result = run_scenario(ROOT / "scenarios" / "test1.yaml", ["duration=3.0"], out=tmp_path / "run",
                          figures=False)
    plant_fmu = LoggedFMU(ROOT / "fmus" / "TwoMassPlant.fmu")
    controller_fmu = LoggedFMU(ROOT / "fmus" / "TwoMassController.fmu")
    plant = initialised(plant_fmu, {"T2": 2 * 0.203})
    controller = initialised(controller_fmu)
    p, c = plant_fmu.vr, controller_fmu.vr
    recorded = []
    me = 0.0
    times = result.columns["time"]
    for k, t in enumerate(times):
        # the plant first: its inputs from the bus (the controller's torque of the last step)
        plant.setReal([p["me"], p["mL"]], [me, result.columns["load_torque"][k]])
        w1, w2, ms = plant.getReal([p["w1"], p["w2"], p["ms"]])
        # then the controller, with the plant's states of this step
        controller.setReal([c["wRef"], c["w1"], c["w2"], c["ms"]], [result.columns["speed_reference"][k], w1, w2, ms])
        (me,) = controller.getReal([c["me"]])
        recorded.append((w1, w2, ms, me))
        if k + 1 < len(times):
            plant.setReal([p["me"]], [me])  # refreshed: the torque of t_k drives [t_k, t_k+1]
            plant.doStep(float(t), 0.005)
            controller.doStep(float(t), 0.005)
    plant.freeInstance()
    controller.freeInstance()
    plant_fmu.close()
    controller_fmu.close()
    recorded = np.array(recorded)
    for i, name in enumerate(("w1", "w2", "ms", "me")):
        assert np.array_equal(recorded[:, i], result.columns[name]), name
    assert result.complete and set(result.absolute) == {"MNEKF", "MNEKF.NEKF1", "MNEKF.NEKF2"}


def test_split_drive_is_close_to_the_continuous_drive_fmu(tmp_path):
    """Sampling the controller at 5 ms (test 1: plant and controller FMUs) changes the loop only
    a little against the controller inside the drive FMU (the slow-filter test 1)."""
    split = run_scenario(ROOT / "scenarios" / "test1.yaml", ["duration=6.0"], out=tmp_path / "a", figures=False)
    whole = run_scenario(ROOT / "scenarios" / "paper" / "test1_slow.yaml", ["duration=6.0", "outputs.figures=false"],
                         out=tmp_path / "b")
    for name, tolerance in (("w1", 0.02), ("w2", 0.02), ("ms", 0.1)):
        difference = np.abs(split.columns[name] - whole.columns[name]).max()
        assert 0 < difference < tolerance, (name, difference)


SI_PLANT = """\
within;
package Vendor "A plant as a vendor might ship it: SI units, inertias and stiffness"
  model TwoInertias "Two inertias coupled by a torsional spring"
    parameter Real J1(unit = "kg.m2", min = 1e-9) = 0.004413 "Motor inertia";
    parameter Real J2(unit = "kg.m2", min = 1e-9) = 0.008826 "Load inertia";
    parameter Real c(unit = "N.m/rad", min = 1e-9) = 8.3612 "Shaft stiffness";
    input Real tauMotor(unit = "N.m") "Motor torque";
    input Real tauLoad(unit = "N.m") "Load torque";
    output Real omegaMotor(unit = "rad/s", start = 0, fixed = true) "Motor speed";
    output Real omegaLoad(unit = "rad/s", start = 0, fixed = true) "Load speed";
    output Real tauShaft(unit = "N.m", start = 0, fixed = true) "Shaft torque";
  equation
    J1*der(omegaMotor) = tauMotor - tauShaft;
    J2*der(omegaLoad) = tauShaft - tauLoad;
    der(tauShaft) = c*(omegaMotor - omegaLoad);
  end TwoInertias;
end Vendor;
"""


def test_a_vendor_plant_in_SI_units_swaps_in_through_the_mapping(tmp_path):
    """A plant FMU in SI units (built here from Modelica) replaces ours: the scenario maps
    names and units (pu = SI / base), and the run reproduces the per-unit one."""
    import yaml

    from cosim.compiler import BuildOptions, build_fmu

    omega_n, torque_n = 151.8, 3.3  # rad/s and N.m of the base
    T1, T2, Tc = 0.203, 2 * 0.203, 0.0026
    package = tmp_path / "Vendor"
    package.mkdir()
    (package / "package.mo").write_text(SI_PLANT)
    fmu = build_fmu(BuildOptions(model="Vendor.TwoInertias", roots=(tmp_path,), output=tmp_path / "Vendor.fmu"))
    spec = yaml.safe_load((ROOT / "scenarios" / "test1.yaml").read_text())
    spec["duration"] = 4.0
    spec["plant"] = {
        "fmu": str(fmu),
        "parameters": {"J1": T1 * torque_n / omega_n, "J2": T2 * torque_n / omega_n, "c": torque_n / (Tc * omega_n)},
        "inputs": {"tauMotor": {"source": "me", "scale": torque_n},
                   "tauLoad": {"source": "load_torque", "scale": torque_n}},
        "outputs": {"w1": {"source": "omegaMotor", "scale": 1 / omega_n},
                    "w2": {"source": "omegaLoad", "scale": 1 / omega_n},
                    "ms": {"source": "tauShaft", "scale": 1 / torque_n}},
    }
    spec["components"][0]["fmu"] = str(ROOT / "fmus" / "TwoMassController.fmu")
    spec["truth"] = {"T2": "2 T2N"}
    path = tmp_path / "vendor.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    # cosim check reads the units: the mapping as given resolves; a speed left unscaled and a
    # torque mapped onto a speed are what it reports
    assert cosim("check", path).returncode == 0
    unscaled = cosim("check", path, "--set", "plant.outputs.w1=omegaMotor", "--set", "plant.outputs.w2=tauShaft")
    assert unscaled.returncode == 1 and len(unscaled.stdout.strip().splitlines()) == 2
    assert "plant.outputs.w1: w1 is per unit; 'omegaMotor' of Vendor.fmu is in rad/s: give plant.base" in unscaled.stdout
    assert "plant.outputs.w2: unit mismatch: w2 is a speed; 'tauShaft' of Vendor.fmu is in N.m, a torque" in unscaled.stdout
    vendor = run_scenario(path, out=tmp_path / "vendor", figures=False)
    ours = run_scenario(ROOT / "scenarios" / "test1.yaml", ["duration=4.0"], out=tmp_path / "ours", figures=False)
    for name in ("w1", "w2", "ms", "me", "MNEKF.T2"):
        assert np.abs(vendor.columns[name] - ours.columns[name]).max() < 1e-6, name
    assert np.all(vendor.columns["T2"] == 2 * 0.203)
    assert vendor.absolute["MNEKF"]["T2"] == pytest.approx(ours.absolute["MNEKF"]["T2"], rel=1e-4)
