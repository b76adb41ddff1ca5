"""The estimator exported as FMUs (native and Python-driven) and the coupled system as
SSP: inside fmpy, inside our own master, inside OSP libcosim and Vico ecos."""

from __future__ import annotations

import gc
import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import psutil
import pytest
import yaml
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from conftest import ROOT
from cosim.export import interop
from cosim.fmi.fmu_logging import callbacks2, forget
from fmu_support import LoggedFMU
from scenario_support import cosim

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("export")

TEST4 = ROOT / "scenarios" / "test4.yaml"
STEP = ROOT / "scenarios" / "export_step.yaml"
TS = 0.005


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """test4's estimator as both kinds of FMU, and export_step's system as SSPs."""
    folder = tmp_path_factory.mktemp("export")
    out = {}
    for kind in ("native", "python"):
        out[kind] = folder / f"MNEKF_{kind}.fmu"
        completed = cosim("export-estimator", TEST4, "--kind", kind, "-o", out[kind])
        assert completed.returncode == 0, completed.stderr
        out[f"ssp_{kind}"] = folder / f"step_{kind}.ssp"
        completed = cosim("export-ssp", STEP, "--kind", kind, "-o", out[f"ssp_{kind}"])
        assert completed.returncode == 0, completed.stderr
    out["folder"] = folder
    return out


@pytest.fixture(scope="module")
def test4_data():
    """test4's plant run: what its estimator saw, and the in-process estimator's columns."""
    from cosim.scenario import load_scenario
    from cosim.studies.sweep import simulate_trajectory

    scenario, _ = load_scenario(TEST4)
    columns = simulate_trajectory(str(TEST4), {})
    me, w1 = columns["me"], columns["w1_measured"]
    estimator = scenario.estimators[0].build(scenario.step)
    expected = np.zeros((len(me), len(estimator.columns)))
    for k in range(len(me)):
        estimator.step_into(me[k], w1[k], expected[k])
    return me, w1, expected, estimator.columns


class Stepper:
    """An FMU instance stepped by hand through fmpy, by variable names."""

    def __init__(self, path: Path, name: str, parameters: dict | None = None, log: list | None = None):
        self.log = log
        self.description = read_model_description(str(path))
        self.refs = {v.name: v.valueReference for v in self.description.modelVariables}
        self.outputs = [v.name for v in self.description.modelVariables if v.causality == "output"]
        self.directory = extract(str(path))
        self.fmu = FMU2Slave(guid=self.description.guid, unzipDirectory=self.directory, instanceName=name,
                             modelIdentifier=self.description.coSimulation.modelIdentifier)
        callbacks = None
        if log is not None:  # through the process's one logger (cosim.fmi.fmu_logging says why)
            callbacks = self._callbacks = callbacks2(id(self), lambda status, text: log.append(text),
                                                  proxy=True)
        self.fmu.instantiate(callbacks=callbacks)
        if log is not None:  # pythonfmu forwards messages, errors included, only with debug logging on
            self.fmu.setDebugLogging(True, [])
        self.fmu.setupExperiment(startTime=0.0)
        if parameters:
            self.set(parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set(self, values: dict) -> None:
        self.fmu.setReal([self.refs[n] for n in values], list(values.values()))

    def get(self, names) -> list[float]:
        return self.fmu.getReal([self.refs[n] for n in names])

    def replay(self, me, w1, Ts: float) -> np.ndarray:
        """Every output after each of ``len(me)`` steps of ``Ts``, the sample's ``me`` and ``w1`` set
        before its step, ``(N, outputs)``; the instance is closed after it."""
        got = np.zeros((len(me), len(self.outputs)))
        try:
            for k in range(len(me)):
                self.set({"me": me[k], "w1": w1[k]})
                self.fmu.doStep(k * Ts, Ts)
                got[k] = self.get(self.outputs)
        finally:
            self.close()
        return got

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        forget(id(self))
        shutil.rmtree(self.directory, ignore_errors=True)


def scale_error(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float((np.abs(a - b).max(axis=0) / np.maximum(np.abs(b).max(axis=0), 1e-300)).max())


@pytest.mark.parametrize("kind", ["native", "python"])
def test_the_estimator_fmus_validate(exported, kind):
    assert validate_fmu(str(exported[kind])) == []


@pytest.mark.parametrize("kind", ["native", "python"])
def test_stepped_by_fmpy_the_fmu_equals_the_in_process_estimator(exported, test4_data, kind):
    me, w1, expected, columns = test4_data
    stepper = Stepper(exported[kind], "estimator")
    assert stepper.outputs == [f"fused.{c.split('.', 1)[1]}" if c.count(".") == 1 else c.split(".", 1)[1]
                               for c in columns]
    got = stepper.replay(me, w1, TS)
    assert scale_error(got, expected) <= 1e-12


@pytest.mark.parametrize("kind", ["native", "python"])
def test_cosim_run_with_the_estimator_fmu_reproduces_the_in_process_metrics(exported, tmp_path, kind):
    scenario = yaml.safe_load(TEST4.read_text())
    for spec in [scenario["plant"], *scenario.get("components", [])]:
        spec["fmu"] = str((TEST4.parent / spec["fmu"]).resolve())
    scenario["estimators"] = [{"name": "MNEKF", "type": "FMU", "fmu": str(exported[kind])}]
    scenario["outputs"] = {"formats": ["csv"], "figures": False}
    (tmp_path / "fmu.yaml").write_text(yaml.safe_dump(scenario))
    for path, out in ((tmp_path / "fmu.yaml", tmp_path / "fmu"), (TEST4, tmp_path / "in_process")):
        completed = cosim("run", path, "--out", out, "--no-figures")
        assert completed.returncode == 0, completed.stderr
    fmu, in_process = (json.loads((tmp_path / f / "metrics.json").read_text()) for f in ("fmu", "in_process"))
    assert set(fmu["absolute"]) == set(in_process["absolute"]) == {"MNEKF", "MNEKF.NEKF1", "MNEKF.NEKF2",
                                                                   "MNEKF.NEKF3"}
    for label, errors in in_process["absolute"].items():
        for variable, value in errors.items():
            assert fmu["absolute"][label][variable] == pytest.approx(value, rel=1e-9, abs=0), (label, variable)
    assert json.loads((tmp_path / "fmu" / "run.json").read_text())["estimators"]["MNEKF"]["kind"] == "FMU"


# -- the coupled system in third-party masters ------------------------------------------

STEPS = 400
OBSERVED = ["fused.w1", "fused.T2", "NEKF1.T2", "NEKF2.weight"]


def jacobi_reference(ssp: Path, folder: Path) -> np.ndarray:
    """The SSP's plant and estimator FMUs stepped by hand with fmpy, in parallel (Jacobi):
    the estimator's inputs are the plant's outputs of t_k for the step from t_k."""
    with zipfile.ZipFile(ssp) as archive:
        archive.extractall(folder)
    plant = Stepper(folder / "resources" / "TwoMassDrive.fmu", "plant", {"T2": 0.406, "wRef": 1.0, "mL": 0.5})
    estimator = Stepper(next((folder / "resources").glob("MNEKF*.fmu")), "MNEKF")
    rows = []
    try:
        for k in range(STEPS):
            me, w1 = plant.get(["me", "w1"])
            estimator.set({"me": me, "w1": w1})
            plant.fmu.doStep(k * TS, TS)
            estimator.fmu.doStep(k * TS, TS)
            rows.append(estimator.get(OBSERVED))
    finally:
        plant.close()
        estimator.close()
    return np.array(rows)


@pytest.mark.parametrize("kind", ["native", "python"])
def test_libcosim_and_ecos_reproduce_the_jacobi_loop_from_the_ssp_and_their_apis(exported, tmp_path, kind):
    ssp = exported[f"ssp_{kind}"]
    reference = jacobi_reference(ssp, tmp_path / "ssp")
    # the comparison has the power to see a master that steps the estimator one sample early or
    # late (Gauss-Seidel instead of Jacobi): that shifts the rows by far more than its bound
    assert scale_error(reference[1:], reference[:-1]) > 1e3 * 1e-9
    resources = tmp_path / "ssp" / "resources"
    components = {"plant": resources / "TwoMassDrive.fmu", "MNEKF": next(resources.glob("MNEKF*.fmu"))}
    initial = {"plant": {"T2": 0.406, "wRef": 1.0, "mL": 0.5}}
    connections = [("plant", "me", "MNEKF", "me"), ("plant", "w1", "MNEKF", "w1")]
    runs = {
        "libcosim, SSP": interop.libcosim_run(ssp, STEPS, {"MNEKF": OBSERVED}),
        "libcosim, API": interop.libcosim_api_run(components, initial, connections, TS, STEPS, {"MNEKF": OBSERVED}),
    }
    runs["ecos, SSP"] = interop.ecos_run(TS, STEPS, {"MNEKF": OBSERVED}, ssp=ssp)
    runs["ecos, API"] = interop.ecos_run(TS, STEPS, {"MNEKF": OBSERVED}, components=components, initial=initial,
                                         connections=connections)
    for master, rows in runs.items():
        assert scale_error(np.array(rows["MNEKF"]), reference) <= 1e-9, master


def test_fmpy_simulates_the_ssp(exported):
    from fmpy.ssp.simulation import simulate_ssp

    from fmpy.ssp.ssd import Parameter, ParameterSet

    # fmpy applies a parameter set it is given, not the SSD's own parameter bindings
    values = {"plant.T2": 0.406, "plant.wRef": 1.0, "plant.mL": 0.5}
    parameters = ParameterSet(parameters=[Parameter(name=n, type="Real", value=v) for n, v in values.items()])
    result = simulate_ssp(str(exported["ssp_native"]), stop_time=0.5, step_size=TS, parameter_set=parameters)
    # fmpy records the connectors: the plant drives the estimator's inputs
    assert len(result) >= 100 and np.isfinite(result["MNEKF.w1"]).all()
    assert result["plant.w1"].max() > 0.3
    assert np.allclose(result["MNEKF.w1"][1:], result["plant.w1"][1:], rtol=0, atol=0.05)


def test_the_native_fmu_runs_in_the_ecos_program_without_python(exported, tmp_path):
    program = interop.ecos_program(tmp_path)
    env = interop.ecos_environment()
    env["LD_DEBUG"] = "libs"  # the dynamic loader lists every library it loads
    completed = subprocess.run([str(program), "simulate", "--path", str(exported["native"]), "--stepSize", "0.005",
                                "--stopTime", "0.5", "--noParallel"], capture_output=True, text=True, env=env,
                               cwd=tmp_path)
    assert completed.returncode == 0, completed.stdout[-2000:] + completed.stderr[-2000:]
    loaded = completed.stdout + completed.stderr
    assert "MNEKF_native.so" in loaded or "MNEKF.so" in loaded or "calling init:" in loaded
    assert "libpython" not in loaded
    csv_files = list(tmp_path.rglob("*.csv"))
    assert csv_files, "ecos wrote no results"


def instantiation_cycles(path: Path, count: int) -> tuple[int, LoggedFMU]:
    """``count`` instantiate / initialise / step / free cycles of one loaded FMU; the
    process's resident memory before and after, after a warm-up of 100 cycles.

    The library stays loaded (fmpy's freeInstance would unload it: see
    test_fmu_runtime.py); every cycle goes through the FMU's own functions."""
    fmu = LoggedFMU(path)
    slave = fmu.slave("cycles")
    slave.fmi2FreeInstance(slave.component)
    process = psutil.Process()

    def cycles(n: int) -> None:
        for i in range(n):
            slave.instantiate(callbacks=fmu.callbacks)
            slave.setReal([fmu.vr["R"]], [0.1 * (1 + i % 3)])
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            for k in range(5):
                slave.setReal([fmu.vr["me"], fmu.vr["w1"]], [0.5, 0.01 * k])
                slave.doStep(k * TS, TS)
            slave.terminate()
            slave.fmi2FreeInstance(slave.component)

    try:
        cycles(100)
        gc.collect()
        before = process.memory_info().rss
        cycles(count)
        gc.collect()
        return process.memory_info().rss - before, fmu
    finally:
        fmu.close()


def test_a_thousand_cycles_of_the_native_fmu_leave_the_memory_as_it_was(exported):
    growth, _ = instantiation_cycles(exported["native"], 1000)
    assert growth < 1 << 20, f"{growth / 1024:.0f} KiB more after 1000 cycles"


def test_a_thousand_cycles_of_the_python_fmu_release_every_estimator(exported):
    """Every slave and estimator of ours is released with its instance. pythonfmu itself
    (0.7.0) keeps about 2.6 KiB per instantiation in the process (its findClass keeps a list
    and strings, and adds the resources folder to sys.path, at every instantiation; its
    own one-variable example keeps 7.8 KiB): measured by tests/benchmarks/bench_export.py
    and reported in the documentation, not asserted here."""
    from cosim.export.python_slave import EstimatorSlave
    from estimators.native.mnekf import NativeMNEKF

    def alive(kind) -> int:
        return sum(isinstance(o, kind) for o in gc.get_objects())

    instantiation_cycles(exported["python"], 1000)
    assert alive(EstimatorSlave) == 0 and alive(NativeMNEKF) == 0


@pytest.mark.parametrize("kind", ["native", "python"])
@pytest.mark.parametrize("parameter, value, words", [
    ("R", -1.0, "R"),
    ("Ts", 0.0, "Ts"),
    ("NEKF1.T2_initial", 0.0, "T2_initial"),
])
def test_bad_parameters_are_an_fmi2_error_with_a_message(exported, kind, parameter, value, words):
    log: list[str] = []
    with pytest.raises(FMICallException):
        Stepper(exported[kind], "bad", {parameter: value}, log=log)
    assert any(words in line for line in log), log


@pytest.mark.parametrize("kind", ["native", "python"])
def test_a_step_of_another_size_is_refused_with_a_message(exported, kind):
    log: list[str] = []
    stepper = Stepper(exported[kind], "steps", log=log)
    try:
        with pytest.raises(FMICallException):
            stepper.fmu.doStep(0.0, 2 * TS)
    finally:
        stepper.fmu.freeInstance()
    assert any("sampling time" in line for line in log), log


def test_an_estimator_that_cannot_be_exported_is_a_clear_error(tmp_path):
    scenario = yaml.safe_load(TEST4.read_text())
    for spec in [scenario["plant"], *scenario.get("components", [])]:
        spec["fmu"] = str((TEST4.parent / spec["fmu"]).resolve())
    scenario["estimators"][0]["type"] = "IMM"
    for key in ("gamma", "beta", "changes", "lost_members"):  # the MNEKF's own keys
        scenario["estimators"][0].pop(key)
    path = tmp_path / "imm.yaml"
    path.write_text(yaml.safe_dump(scenario))
    completed = cosim("export-estimator", path, "-o", tmp_path / "imm.fmu")
    assert completed.returncode == 2 and "only NEKF and MNEKF" in completed.stderr
    completed = cosim("export-ssp", TEST4, "-o", tmp_path / "t4.ssp")
    assert completed.returncode == 2 and "load_torque' is of type steps; an SSP has no signal sources" in completed.stderr


@pytest.mark.heavy
def test_an_export_replaces_only_a_file_cosim_wrote(exported, tmp_path):
    """-o names a file that is there: replaced if cosim wrote it (every FMU and SSP it writes
    says so in its description), refused with one line if not, the file untouched."""
    from cosim.written import written_by_cosim

    for name in ("native", "python", "ssp_native", "ssp_python"):
        assert written_by_cosim(exported[name]), name
    assert all(written_by_cosim(fmu) for fmu in (ROOT / "fmus").glob("*.fmu"))
    ours = tmp_path / "again.fmu"
    ours.write_bytes(exported["native"].read_bytes())
    replaced = cosim("export-estimator", TEST4, "-o", ours)
    assert replaced.returncode == 0, replaced.stderr
    theirs = {tmp_path / "mine.fmu": ("export-estimator", TEST4, "-o"), tmp_path / "mine.ssp": ("export-ssp", STEP, "-o"),
              tmp_path / "system.fmu": ("export-system", TEST4, "-o"),
              tmp_path / "plant.fmu": ("build-fmu", "--model", "TwoMassDrive.Plant", "--modelica-path",
                                       ROOT / "modelica", "--output")}
    vendor = next((ROOT / "tests" / "data" / "thirdparty-fmus").rglob("*.fmu"))  # an FMU of another tool
    for path, command in theirs.items():
        path.write_bytes(vendor.read_bytes() if path.suffix == ".fmu" else b"mine\n")
        before = path.read_bytes()
        refused = cosim(*command, path)
        assert refused.returncode == 2 and refused.stderr.count("\n") == 1, refused.stderr
        assert "the file is there and cosim did not write it" in refused.stderr
        assert path.read_bytes() == before
    assert not written_by_cosim(tmp_path / "mine.ssp") and not written_by_cosim(tmp_path / "nothing.fmu")
