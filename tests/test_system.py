"""A system of two FMUs on the bus: the controller FMU and the plant FMU (the shape of a
controller coupled with a vendor's plant), stepped in the documented order."""

from __future__ import annotations

import numpy as np

from conftest import ROOT
from cosim.run import run_scenario
from fmu_support import LoggedFMU


def initialised(fmu, parameters=None):
    slave = fmu.slave()
    for name, value in (parameters or {}).items():
        slave.setReal([fmu.vr[name]], [value])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave


def test_controller_and_plant_fmus_are_coupled_as_documented(tmp_path):
    result = run_scenario(ROOT / "scenarios" / "split_drive.yaml", ["duration=3.0"], out=tmp_path / "run",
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
    """Sampling the controller at 5 ms changes the loop only a little."""
    split = run_scenario(ROOT / "scenarios" / "split_drive.yaml", ["duration=6.0"], out=tmp_path / "a", figures=False)
    whole = run_scenario(ROOT / "scenarios" / "test1.yaml", ["duration=6.0", "outputs.figures=false"],
                         out=tmp_path / "b")
    for name, tolerance in (("w1", 0.02), ("w2", 0.02), ("ms", 0.1)):
        difference = np.abs(split.columns[name] - whole.columns[name]).max()
        assert 0 < difference < tolerance, (name, difference)
