"""Coupling modes: sequential (the default: FMUs visited in order) and parallel (Jacobi, every
FMU on the values of t_k, as OSP libcosim and Vico ecos step), each proved by stepping the
FMUs by hand, and parallel against libcosim and ecos themselves."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROOT
from cosim.export import interop
from cosim.run import run_scenario
from fmu_support import LoggedFMU
from scenario_support import write

STEPS, TS, T2 = 400, 0.005, 0.406
PLANT, CONTROLLER = ROOT / "fmus" / "TwoMassPlant.fmu", ROOT / "fmus" / "TwoMassController.fmu"


def loop(tmp_path, coupling: str):
    spec = {"name": f"loop_{coupling}", "step": TS, "duration": STEPS * TS, "coupling": coupling,
            "plant": {"fmu": str(PLANT), "parameters": {"T2": T2}, "inputs": {"me": "me", "mL": "load"},
                      "outputs": {"w1": "w1", "w2": "w2", "ms": "ms"}},
            "components": [{"name": "controller", "fmu": str(CONTROLLER),
                            "inputs": {"wRef": "ref", "w1": "w1", "w2": "w2", "ms": "ms"}, "outputs": {"me": "me"}}],
            "signals": {"ref": {"type": "constant", "value": 1.0}, "load": {"type": "constant", "value": 0.5}},
            "truth": {"mL": "load", "T2": "T2"}, "estimators": [], "outputs": {"formats": ["csv"], "figures": False}}
    result = run_scenario(write(tmp_path / f"{coupling}.yaml", spec), out=tmp_path / coupling, figures=False)
    return np.column_stack([result.columns[c] for c in ("w1", "w2", "ms", "me")])


def by_hand(parallel: bool) -> np.ndarray:
    """The two FMUs stepped with fmpy: sequential (plant, then the controller on the plant's
    states of t_k) or Jacobi (both read on the inputs of t_k-1, then both set)."""
    plant_fmu, controller_fmu = LoggedFMU(PLANT), LoggedFMU(CONTROLLER)
    plant, controller = plant_fmu.slave(), controller_fmu.slave()
    p, c = plant_fmu.vr, controller_fmu.vr
    plant.setReal([p["T2"]], [T2])
    for slave in (plant, controller):
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
    rows, me = [], 0.0
    controller.setReal([c["wRef"]], [1.0])
    plant.setReal([p["mL"]], [0.5])
    try:
        for k in range(STEPS + 1):
            if parallel:
                w1, w2, ms = plant.getReal([p["w1"], p["w2"], p["ms"]])
                (me,) = controller.getReal([c["me"]])
                plant.setReal([p["me"]], [me])
                controller.setReal([c["w1"], c["w2"], c["ms"]], [w1, w2, ms])
            else:
                plant.setReal([p["me"]], [me])
                w1, w2, ms = plant.getReal([p["w1"], p["w2"], p["ms"]])
                controller.setReal([c["w1"], c["w2"], c["ms"]], [w1, w2, ms])
                (me,) = controller.getReal([c["me"]])
                plant.setReal([p["me"]], [me])
            rows.append((w1, w2, ms, me))
            if k < STEPS:
                plant.doStep(k * TS, TS)
                controller.doStep(k * TS, TS)
    finally:
        plant.freeInstance()
        controller.freeInstance()
        plant_fmu.close()
        controller_fmu.close()
    return np.array(rows)


@pytest.mark.parametrize("coupling", ["sequential", "parallel"])
def test_each_coupling_is_the_documented_stepping_bit_for_bit(tmp_path, coupling):
    ours = loop(tmp_path, coupling)
    assert np.array_equal(ours, by_hand(coupling == "parallel"))


def test_parallel_delays_the_controller_by_one_step(tmp_path):
    """In parallel the torque of t_k is the controller's answer to the plant of t_k-1: the two
    loops part (the delay is real), while each is stable and reaches the reference."""
    sequential, parallel = loop(tmp_path, "sequential"), loop(tmp_path, "parallel")
    assert np.abs(sequential - parallel).max() > 1e-3
    for run in (sequential, parallel):
        assert abs(run[-1, 1] - 1.0) < 0.01


def test_parallel_matches_libcosim_and_ecos(tmp_path):
    """The same plant and controller in OSP libcosim and Vico ecos (built through their APIs,
    the constant reference and load as initial values): libcosim's trajectories of all four
    signals and ecos's of the plant within 1e-12 of ours. ecos reads the controller's torque
    after it has set the inputs of the next step, so its reported torque is the answer to the
    newer states; the plant's trajectory shows the torque that drove it was ours."""
    ours = loop(tmp_path, "parallel")[1:]  # the masters report after each step: t_1 ... t_N
    components = {"plant": PLANT, "controller": CONTROLLER}
    initial = {"plant": {"T2": T2, "mL": 0.5}, "controller": {"wRef": 1.0}}
    connections = [("plant", "w1", "controller", "w1"), ("plant", "w2", "controller", "w2"),
                   ("plant", "ms", "controller", "ms"), ("controller", "me", "plant", "me")]
    observe = {"plant": ["w1", "w2", "ms"], "controller": ["me"]}
    rows = interop.libcosim_api_run(components, initial, connections, TS, STEPS, observe)
    libcosim = np.column_stack([np.array(rows["plant"]), np.array(rows["controller"])])
    assert np.abs(libcosim - ours).max() <= 1e-12
    rows = interop.ecos_run(TS, STEPS, observe, components=components, initial=initial, connections=connections)
    assert np.abs(np.array(rows["plant"]) - ours[:, :3]).max() <= 1e-12
    assert np.ptp(ours[:, 3]) > 1.0  # the torque saturates and comes back: a real test of the loop
