"""The FMU against rumoca's own simulation of the same Modelica source (acceptance 2).

rumoca's simulator (variable-step, rtol 1e-8) integrates the Examples models, whose
references are functions of time switching at multiples of 5 ms. The FMU is stepped by
fmpy at 5 ms with those references, read from rumoca's own result and held over each step,
so both integrate the same signal.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from conftest import MODELICA, T2N
from fmu_support import LoggedFMU, run_drive

rumoca = pytest.importorskip("rumoca")

TOLERANCE = 1e-4  # pu, max abs over the whole run


def simulate_example(model: str, stop: float, params: dict[str, float]):
    compiled = rumoca.Session(roots=[str(MODELICA)]).load(
        str(MODELICA / "TwoMassDrive" / "package.mo"), model=model
    )
    config = rumoca.SimConfig(rtol=1e-8, atol=1e-10, dt=0.005)
    frame = compiled.simulate(t=(0, stop), dt=0.005, config=config, params=params).to_dataframe()
    # At an event rumoca reports the instant twice (the two times may differ in the last
    # bit); the value after the event is what the FMU sees once the master has set the new
    # inputs.
    grid = np.round(frame.index.to_numpy() / 0.005).astype(int)
    frame = frame[~pd.Index(grid).duplicated(keep="last")]
    frame.index = grid[~pd.Index(grid).duplicated(keep="last")] * 0.005
    return frame


@pytest.mark.parametrize("factor", [0.5, 3.5, 6.5])
def test_drive_fmu_matches_rumoca(drive_fmu, factor):
    reference = simulate_example(
        "TwoMassDrive.Examples.ReversalsAndLoadSteps", 12.0, {"T2": factor * T2N}
    )
    time = reference.index.to_numpy()
    assert time[-1] == pytest.approx(12.0) and len(time) == 2401
    fmu = LoggedFMU(drive_fmu)
    try:
        result = run_drive(
            fmu,
            time,
            {"wRef": reference["drive.wRef"].to_numpy(), "mL": reference["drive.mL"].to_numpy()},
            ["w1", "w2", "ms", "me"],
            {"T2": factor * T2N},
        )
    finally:
        fmu.close()
    expected = reference[["drive.w1", "drive.w2", "drive.ms", "drive.me"]].to_numpy()
    error = np.abs(result - expected).max(axis=0)
    print(f"T2 = {factor} T2N: max |FMU - rumoca| for w1, w2, ms, me = {error}")
    assert np.all(error <= TOLERANCE), error
    # The run is a real test of the dynamics: the speed reverses and the torque saturates.
    assert expected[:, 1].max() > 0.9 and expected[:, 1].min() < -0.9
    assert np.abs(expected[:, 3]).max() == pytest.approx(3.0)


def test_plant_fmu_matches_rumoca(tmp_path):
    """The exporter on the open-loop Plant alone, its undamped shaft oscillation included."""
    from cosim.compiler import BuildOptions, build_fmu

    fmu_path = build_fmu(
        BuildOptions(
            model="TwoMassDrive.Plant",
            roots=(MODELICA,),
            output=tmp_path / "Plant.fmu",
            identifier="TwoMassPlant",
        )
    )
    reference = simulate_example("TwoMassDrive.Examples.PlantTorqueSteps", 2.0, {"T2": 2 * T2N})
    time = reference.index.to_numpy()
    fmu = LoggedFMU(fmu_path)
    try:
        result = run_drive(
            fmu,
            time,
            {"me": reference["plant.me"].to_numpy(), "mL": reference["plant.mL"].to_numpy()},
            ["w1", "w2", "ms"],
            {"T2": 2 * T2N},
        )
    finally:
        fmu.close()
    expected = reference[["plant.w1", "plant.w2", "plant.ms"]].to_numpy()
    error = np.abs(result - expected).max(axis=0)
    assert np.all(error <= TOLERANCE), error
    assert np.ptp(expected[:, 2]) > 0.5  # the shaft torque really oscillates


def test_adaptive_controller_fmu_matches_rumoca(project_root):
    """The checked-in adaptive controller with every input stepped, T2Hat beyond both bounds
    of the design interval and the torque into its limit."""
    reference = simulate_example("TwoMassDrive.Examples.AdaptiveControllerSteps", 2.0, {})
    time = reference.index.to_numpy()
    names = ("wRef", "w1", "w2", "ms", "mL", "T2Hat")
    fmu = LoggedFMU(project_root / "fmus" / "AdaptiveController.fmu")
    try:
        result = run_drive(fmu, time, {n: reference[f"controller.{n}"].to_numpy() for n in names},
                           ["me", "T2Design", "xI"])
    finally:
        fmu.close()
    expected = reference[["controller.me", "controller.T2Design", "controller.xI"]].to_numpy()
    error = np.abs(result - expected).max(axis=0)
    assert np.all(error <= TOLERANCE), error
    # the test exercises what it says: both bounds and the limit
    assert set(np.round(expected[:, 1] / T2N, 6)) >= {0.5, 6.5} and np.abs(expected[:, 0]).max() == pytest.approx(3.0)
