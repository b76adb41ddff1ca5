"""A vendor's FMU that no project code built: read with the units the scenario states, never
wrongly in silence; `cosim check` refuses what `cosim run` refuses; a diverging or refusing
FMU is said plainly."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from scenario_support import cosim, write

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("vendor_fmu")

pytest.importorskip("pythonfmu")

SPEED, TORQUE = 151.8, 3.3  # the drive's 1 pu (rad/s, N·m), from the motor's data sheet
VENDOR_SCRIPT = ROOT / "tests" / "data" / "vendor" / "VendorTwoInertia.py"


def build(script: Path, folder: Path, pythonpath: Path | None = None) -> Path:
    """Build a pythonfmu FMU from ``script`` into ``folder`` (in a child process: the build
    imports the script)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(pythonpath or ""),
                                                                     os.environ.get("PYTHONPATH", "")])))
    code = ("import sys; from pythonfmu.builder import FmuBuilder; "
            "print(FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2]))")
    completed = subprocess.run([sys.executable, "-c", code, str(script), str(folder)], capture_output=True, text=True,
                               env=env)
    assert completed.returncode == 0, completed.stderr
    return Path(completed.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def vendor_fmu(tmp_path_factory) -> Path:
    return build(VENDOR_SCRIPT, tmp_path_factory.mktemp("vendor"))


def vendor_scenario(fmu: Path, J_load: float, bare: bool = False) -> dict:
    """Our state controller closing the vendor's drive, the MNEKF identifying its load inertia."""
    mechanics = {"T1": {"source": "J_motor", "unit": "kg.m2"}, "T2": {"source": "J_load", "unit": "kg.m2"},
                 "Tc": {"source": "c_shaft", "unit": "N.m/rad"}}
    if bare:
        mechanics = {which: entry["source"] for which, entry in mechanics.items()}
    return {
        "name": "vendor_pythonfmu", "T2N": 0.203, "step": 0.005, "duration": 8.0,
        "plant": {
            "fmu": str(fmu), "base": {"speed": SPEED, "torque": TORQUE}, "mechanics": mechanics,
            "parameters": {"J_load": J_load},
            "inputs": {"tau_motor": {"source": "me", "unit": "N.m"}, "tau_load": {"source": "load_torque", "unit": "N.m"}},
            "outputs": {"w1": {"source": "w_motor", "unit": "rad/s"}, "w2": {"source": "w_load", "unit": "rad/s"},
                        "ms": {"source": "tau_shaft", "unit": "N.m"}},
        },
        "components": [{"name": "controller", "fmu": str(ROOT / "fmus" / "TwoMassController.fmu"),
                        "parameters": {"T1": "plant", "Tc": "plant"},
                        "inputs": {"wRef": "speed_reference", "w1": "w1", "w2": "w2", "ms": "ms"},
                        "outputs": {"me": "me"}}],
        "order": ["plant", "controller"],
        # the speed and load profile of the identification template, scenarios/identify.yaml
        "signals": {"speed_reference": {"type": "reversal", "amplitude": 1.0, "period": 3.0, "start": 0.05,
                                        "ramp_time": 0.5},
                    "load_torque": {"type": "steps", "steps": [[1.0, 0.4], [3.5, 0.7], [6.0, 0.2]]}},
        "noise": {"seed": 1, "std": {"w1": 0.001}},
        "estimators": [{"name": "MNEKF", "type": "MNEKF", "initial_T2": ["6.5 T2N", "2 T2N", "0.5 T2N"],
                        "filter": {"T1": "plant", "Tc": "plant"}}],
        "outputs": {"formats": ["csv"], "figures": False},
    }


@pytest.mark.parametrize("J_load", [0.0089, 0.0331])  # about 2 and 7.5 times the motor's inertia
def test_a_vendor_fmu_without_units_identifies_its_load_inertia(tmp_path, vendor_fmu, J_load):
    path = write(tmp_path / "vendor.yaml", vendor_scenario(vendor_fmu, J_load))
    check = cosim("check", path)
    assert check.returncode == 0, check.stdout + check.stderr
    run = cosim("run", path, "--out", tmp_path / "out")
    assert run.returncode == 0, run.stderr
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    estimate = status["identification"]["T2"]["MNEKF"]
    assert estimate["J_load_kg_m2"] == pytest.approx(J_load, rel=0.02)
    import pandas as pd

    frame = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    J = frame["MNEKF.T2"].to_numpy() * TORQUE / SPEED
    late = frame["time"].to_numpy() >= 1.0
    assert np.abs(J[late] / J_load - 1).max() <= 0.05
    # the truth is the load inertia in seconds: T2 = J w_N / M_N
    assert frame["T2"].to_numpy() == pytest.approx(J_load * SPEED / TORQUE, rel=1e-12)


def test_bare_names_of_parameters_without_units_are_refused_by_check_and_run(tmp_path, vendor_fmu):
    path = write(tmp_path / "bare.yaml", vendor_scenario(vendor_fmu, 0.0199, bare=True))
    check = cosim("check", path)
    run = cosim("run", path, "--out", tmp_path / "out")
    assert check.returncode != 0 and run.returncode == 2, (check.stdout, run.stderr)
    expected = "plant.mechanics.T1: 'J_motor' of VendorTwoInertia.fmu declares no unit"
    assert expected in check.stdout + check.stderr and expected in run.stderr, (check.stdout, run.stderr)
    assert "unit kg.m2 (an inertia) or s (a time constant)" in run.stderr
    assert not (tmp_path / "out").exists()


def test_a_speed_without_a_unit_is_refused_when_the_drive_has_a_base(tmp_path, vendor_fmu):
    spec = vendor_scenario(vendor_fmu, 0.0199)
    spec["plant"]["outputs"]["w1"] = "w_motor"
    path = write(tmp_path / "nounit.yaml", spec)
    for completed in (cosim("check", path), cosim("run", path, "--out", tmp_path / "o")):
        text = completed.stdout + completed.stderr
        assert completed.returncode != 0, text
        assert "plant.outputs.w1: w1 <- 'w_motor' of VendorTwoInertia.fmu, which declares no unit" in text, text


def test_a_truth_set_through_a_connection_is_converted_to_seconds(tmp_path, vendor_fmu):
    """A connection into the load inertia moves the recorded true T2, in s (not kg·m²)."""
    spec = vendor_scenario(vendor_fmu, 0.0199)
    spec["duration"] = 1.0
    spec["connections"] = [{"from": "MNEKF.T2", "to": "plant.J_load", "scale": TORQUE / SPEED}]
    result = __import__("cosim.run", fromlist=["run_scenario"]).run_scenario(
        write(tmp_path / "connected.yaml", spec), out=tmp_path / "out", figures=False)
    assert result.complete
    truth, estimate = result.columns["T2"], result.columns["MNEKF.T2"]
    # the connection writes the estimate of sample k-1 at sample k (one step later)
    assert np.allclose(truth[2:], estimate[1:-1], rtol=1e-12)


def test_an_off_grid_reset_and_an_off_grid_event_act_at_the_same_sample(tmp_path):
    """Both at the first sample at or after their time (1.0025 s: sample 201, not 200)."""
    from cosim.run import Simulation
    from cosim.run.estimators import build_estimators, close_estimators
    from cosim.scenario import load_scenario
    from scenario_support import base_scenario

    spec = base_scenario(duration=2.0)
    spec["plant"]["events"] = [{"time": 1.0025, "set": {"T2": "1 T2N"}}]
    spec["estimators"][0]["resets"] = [{"time": 1.0025, "filters": [1]}]
    scenario, document = load_scenario(write(tmp_path / "grid.yaml", spec))
    estimators = build_estimators(scenario, document)
    simulation = Simulation(scenario, document, estimators, progress=False)
    try:
        event_sample = simulation.plan.stage.units[0].events[0].sample
    finally:
        simulation.close()
        close_estimators(estimators)
    assert event_sample == 201 and list(estimators[0].resets) == [201]


def test_a_diverging_fmu_stops_the_run_with_the_time_variable_and_value(tmp_path, vendor_fmu):
    """A negative shaft stiffness: the trajectory grows without bound; the run stops where it
    leaves the limit, incomplete, and keeps what it recorded."""
    spec = vendor_scenario(vendor_fmu, 0.0199)
    spec["plant"]["parameters"]["c_shaft"] = -8.3612
    spec["components"], spec["order"], spec["estimators"] = [], None, []
    spec["plant"]["mechanics"] = {}
    spec["signals"]["motor_torque"] = {"type": "constant", "value": 0.1}
    spec["plant"]["inputs"] = {"tau_motor": {"source": "motor_torque", "unit": "N.m"},
                               "tau_load": {"source": "load_torque", "unit": "N.m"}}
    spec = {k: v for k, v in spec.items() if v is not None}
    path = write(tmp_path / "diverging.yaml", spec)
    completed = cosim("run", path, "--out", tmp_path / "out")
    assert completed.returncode == 1, completed.stderr
    assert "INCOMPLETE" in completed.stdout and "the FMU diverged" in completed.stdout, completed.stdout
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    stop = status["stopped"]
    assert status["complete"] is False and 0 < stop["sample"] < 1600, stop
    assert "plant.w_" in stop["message"] or "plant.tau_shaft" in stop["message"], stop
    import pandas as pd

    frame = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert len(frame) == stop["sample"] and np.all(np.abs(frame[["w1", "w2", "ms"]].to_numpy()) <= 1000)


def test_an_fmu_that_refuses_instantiation_says_why(tmp_path):
    """A PythonFMU whose script needs a module this machine lacks: its own message is quoted."""
    script = tmp_path / "NeedsAModule.py"
    script.write_text(
        "import vendor_module_not_installed_here  # present where the FMU was built\n"
        "from pythonfmu import Fmi2Causality, Fmi2Slave, Real\n\n\n"
        "class NeedsAModule(Fmi2Slave):\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        "        self.w1 = 0.0\n"
        "        self.register_variable(Real('w1', causality=Fmi2Causality.output))\n\n"
        "    def do_step(self, current_time, step_size):\n"
        "        return True\n")
    modules = tmp_path / "site"
    modules.mkdir()
    (modules / "vendor_module_not_installed_here.py").write_text("")
    fmu = build(script, tmp_path / "fmu", pythonpath=modules)
    spec = {"name": "refused", "step": 0.005, "duration": 0.1,
            "plant": {"fmu": str(fmu), "inputs": {}, "outputs": {"w1": "w1"}}}
    path = write(tmp_path / "refused.yaml", spec)
    for completed, stream in ((cosim("run", path, "--out", tmp_path / "out"), "stderr"), (cosim("check", path), "stdout")):
        text = getattr(completed, stream)
        assert "cannot be instantiated" in text and "No module named 'vendor_module_not_installed_here'" in text, text
        assert len(text.strip().splitlines()) == 1, text


def test_an_fmu_that_refuses_a_step_stops_the_run_there_and_says_so(tmp_path):
    """The loop calls doStep through a cffi pointer to fmpy's function (cosim.fmi.fast_calls):
    a step the FMU refuses in the middle of the run stops it at that sample with the call and
    the time named, incomplete, the rows before it kept."""
    script = tmp_path / "StopsAt.py"
    script.write_text(
        "from pythonfmu import Fmi2Causality, Fmi2Slave, Real\n\n\n"
        "class StopsAt(Fmi2Slave):\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        "        self.w1 = 0.0\n"
        "        self.register_variable(Real('w1', causality=Fmi2Causality.output))\n\n"
        "    def do_step(self, current_time, step_size):\n"
        "        self.w1 = current_time\n"
        "        return current_time < 0.0499  # refuses the step from t = 0.05 s\n")
    fmu = build(script, tmp_path / "fmu")
    spec = {"name": "refusing", "step": 0.005, "duration": 0.2,
            "plant": {"fmu": str(fmu), "inputs": {}, "outputs": {"w1": "w1"}}}
    completed = cosim("run", write(tmp_path / "refusing.yaml", spec), "--out", tmp_path / "out")
    assert completed.returncode == 1, completed.stderr
    assert "INCOMPLETE" in completed.stdout and "doStep at t = 0.05 s failed" in completed.stdout, completed.stdout
    stop = json.loads((tmp_path / "out" / "run.json").read_text())["stopped"]
    assert stop["sample"] == 11 and "fmi2DoStep" in stop["message"], stop  # the step from sample 10 to 11
    import pandas as pd

    frame = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert len(frame) == 11 and frame["w1"].iloc[-1] == pytest.approx(0.045)


def test_check_reports_what_the_run_refuses_at_the_same_key(tmp_path):
    """A misspelt estimator input, a bus name nothing writes, an interface the FMU lacks."""
    from scenario_support import base_scenario

    cases = []
    spec = base_scenario()
    spec["estimators"][1]["inputs"] = {"u": "me", "y": "w1_typo"}
    cases.append(("misspelt", spec, "estimators[1].inputs.y"))
    spec = base_scenario()
    spec["plant"]["outputs"] = {"w1": "w1", "w2": "w2", "ms": "ms"}  # me is not mapped: nothing writes it
    cases.append(("unwritten", spec, "estimators[0].inputs.u: nothing writes 'me'"))
    # our exporter's FMI 3.0 FMUs are Co-Simulation only
    fmi3 = tmp_path / "TwoMassPlant3.fmu"
    built = cosim("build-fmu", "--model", "TwoMassDrive.Plant", "--identifier", "TwoMassPlant", "--fmi-version", "3",
                  "-o", fmi3, "--modelica-path", ROOT / "modelica")
    assert built.returncode == 0, built.stderr
    spec = base_scenario(estimators=[])
    spec["plant"] = {"fmu": str(fmi3), "interface": "model-exchange", "inputs": {"me": "speed_reference"},
                     "outputs": {"w1": "w1"}}
    cases.append(("interface", spec, "plant.interface: TwoMassPlant3.fmu has no model-exchange interface"))
    for what, spec, key in cases:
        path = write(tmp_path / f"{what}.yaml", spec)
        run = cosim("run", path, "--out", tmp_path / f"out_{what}")
        check = cosim("check", path)
        assert run.returncode == 2 and check.returncode == 1, (what, run.stderr, check.stdout)
        run_line = run.stderr.strip().removeprefix("cosim run: error: ")
        assert key in run_line and check.stdout.strip().splitlines() == [run_line], (what, run_line, check.stdout)


@pytest.mark.heavy
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind: apt-get install valgrind (as .ci/run does)")
def test_a_pythonfmu_fmu_leaves_nothing_to_free_twice_at_exit(vendor_fmu):
    """PythonFMU's export library resets its static interpreter state once more at process exit,
    after the static's destructor ran (``cosim.fmi.cosimulation.release_embedded_python``):
    on some heaps the process then aborts after a complete run. Under valgrind, opening and
    closing the FMU must leave no invalid access by the FMU's own binary at exit."""
    code = ("import sys; from pathlib import Path; from cosim.fmi.cosimulation import FmuRuntime; "
            "FmuRuntime(Path(sys.argv[1])).close()")
    completed = subprocess.run(["valgrind", "--error-limit=no", sys.executable, "-c", code, str(vendor_fmu)],
                               capture_output=True, text=True, env=dict(os.environ, PYTHONMALLOC="malloc"))
    assert completed.returncode == 0, completed.stderr[-2000:]
    lines = [re.sub(r"^==\d+== ?", "", line) for line in completed.stderr.splitlines() if line.startswith("==")]
    errors = "\n".join(lines).split("\n\n")  # valgrind separates its reports by an empty line
    by_the_fmu = [error for error in errors if error.startswith("Invalid") and "VendorTwoInertia.so" in error]
    assert "ERROR SUMMARY" in completed.stderr  # valgrind ran to the end
    assert not by_the_fmu, "\n\n".join(by_the_fmu)[:2000]
