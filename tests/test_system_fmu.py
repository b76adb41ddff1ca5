"""The whole co-simulation as one FMU: the pythonfmu system FMU (our master inside) and
fmpy's container FMU (plant FMU + native estimator FMU), in fmpy, libcosim and ecos."""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from conftest import ROOT
from cosim.export import interop
from scenario_support import cosim
from test_export import Stepper

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("system_fmu")

TEST4 = ROOT / "scenarios" / "test4.yaml"
# the container holds one plant FMU and the estimator FMU: test 4 on the one-FMU drive
ONE_FMU = ROOT / "scenarios" / "paper" / "test4_slow.yaml"
TS = 0.005
EXTERNAL = ("speed_reference", "load_torque")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    folder = tmp_path_factory.mktemp("system")
    out = {"python": folder / "Test4System.fmu", "container": folder / "Test4Container.fmu", "folder": folder}
    completed = cosim("export-system", TEST4, *[a for n in EXTERNAL for a in ("--external", n)], "-o", out["python"])
    assert completed.returncode == 0, completed.stderr
    completed = cosim("export-system", ONE_FMU, "--kind", "container", "-o", out["container"])
    assert completed.returncode == 0, completed.stderr
    for name, path, extra in (("test4", TEST4, []), ("one_fmu_noise_free", ONE_FMU, ["--set", "noise.std.w1=0"])):
        completed = cosim("run", path, "--out", folder / name, "--no-figures", *extra)
        assert completed.returncode == 0, completed.stderr
    return out


@pytest.fixture(scope="module")
def signals():
    from cosim.run.signals import build_signal
    from cosim.scenario import load_scenario

    scenario, _ = load_scenario(TEST4)
    time = np.arange(scenario.samples) * scenario.step
    return {name: build_signal(scenario.signals[name], TEST4.parent).values(time) for name in EXTERNAL}


class System(Stepper):
    """An FMI 2 system FMU stepped by fmpy, by names; messages kept (debug logging on)."""

    def __init__(self, path: Path, name: str = "system"):
        super().__init__(path, name, log=[])

    def run(self, signals: dict, steps: int, samples_per_step: int = 1) -> pd.DataFrame:
        rows = []
        for k in range(steps):
            j = k * samples_per_step
            self.fmu.setReal([self.refs[n] for n in signals], [float(v[j]) for v in signals.values()])
            self.fmu.doStep(j * TS, samples_per_step * TS)
            rows.append(self.fmu.getReal([self.refs[n] for n in self.outputs]))
        return pd.DataFrame(rows, columns=self.outputs)



@pytest.mark.parametrize("kind", ["python", "container"])
def test_the_system_fmus_validate(built, kind):
    assert validate_fmu(str(built[kind])) == []


def test_the_system_fmu_reproduces_cosim_run_bit_for_bit(built, signals):
    expected = pd.read_csv(built["folder"] / "test4" / "timeseries.csv")
    system = System(built["python"])
    try:
        got = system.run(signals, len(expected))
    finally:
        system.close()
    assert set(got.columns) >= {"w1", "me", "T2", "w1_measured", "MNEKF.w1", "MNEKF.T2"}
    for column in got.columns:  # the outputs after doStep(t_k, Ts) are the row of t_k
        assert np.array_equal(got[column].to_numpy(), expected[column].to_numpy(), equal_nan=True), column


def test_a_host_step_of_several_samples_gives_the_row_of_the_last(built):
    """With inputs that do not change, a host step of two samples must give, after its k-th
    step, the row of sample 2k + 1 of a run stepped one sample at a time."""
    constant = {name: np.full(400, value) for name, value in zip(EXTERNAL, (1.0, 0.5))}
    rows = {}
    for samples in (1, 2):
        system = System(built["python"])
        try:
            rows[samples] = system.run(constant, 200 // samples, samples_per_step=samples)
        finally:
            system.close()
    single, double = rows[1].to_numpy(), rows[2].to_numpy()
    assert np.array_equal(double, single[1::2][: len(double)], equal_nan=True)
    # not the row of the host step's first sample: the drive accelerates, so that one differs
    assert not np.array_equal(double, single[0::2][: len(double)], equal_nan=True)


def container_reference(path: Path, signals: dict, steps: int) -> np.ndarray:
    """The container's two FMUs stepped by hand with fmpy in the container's order: the
    host's inputs, both steps, then the connections (plant me, w1 -> estimator)."""
    folder = Path(tempfile.mkdtemp())
    with zipfile.ZipFile(path) as archive:
        archive.extractall(folder)
    plant = Stepper(ROOT / "fmus" / "TwoMassDrive.fmu", "plant", {"T2": 0.406})
    estimator_fmu = folder / "estimator.fmu"
    shutil.make_archive(str(estimator_fmu.with_suffix("")), "zip", folder / "resources" / "estimator")
    estimator_fmu.with_suffix(".zip").rename(estimator_fmu)
    estimator = Stepper(estimator_fmu, "estimator")
    rows = []
    try:
        estimator.set(dict(zip(("me", "w1"), plant.get(["me", "w1"]))))
        for k in range(steps):
            plant.set({"wRef": signals["speed_reference"][k], "mL": signals["load_torque"][k]})
            plant.fmu.doStep(k * TS, TS)
            estimator.fmu.doStep(k * TS, TS)
            estimator.set(dict(zip(("me", "w1"), plant.get(["me", "w1"]))))
            rows.append(estimator.get(["fused.w1", "fused.T2"]))
    finally:
        plant.close()
        estimator.close()
        shutil.rmtree(folder, ignore_errors=True)
    return np.array(rows)


def test_the_container_fmu_matches_its_documented_order(built, signals):
    description = read_model_description(str(built["container"]))
    refs = {v.name: v.valueReference for v in description.modelVariables}
    directory = extract(str(built["container"]))
    fmu = FMU3Slave(guid=description.guid, unzipDirectory=directory, instanceName="container",
                    modelIdentifier=description.coSimulation.modelIdentifier)
    steps = 600
    rows, plant_w1 = [], []
    try:
        fmu.instantiate()
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        for k in range(steps):
            fmu.setFloat64([refs["wRef"], refs["mL"]], [signals["speed_reference"][k], signals["load_torque"][k]])
            plant_w1.append(fmu.getFloat64([refs["w1"]])[0])
            fmu.doStep(k * TS, TS)
            rows.append(fmu.getFloat64([refs["MNEKF.w1"], refs["MNEKF.T2"]]))
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(directory, ignore_errors=True)
    got = np.array(rows)
    reference = container_reference(built["container"], signals, steps)
    assert np.abs(got - reference).max() <= 1e-9 * np.abs(reference).max()
    # and the plant inside is the scenario's: its w1 at each t_k is cosim run's
    expected = pd.read_csv(built["folder"] / "one_fmu_noise_free" / "timeseries.csv")
    assert np.array_equal(np.array(plant_w1), expected["w1"].to_numpy()[:steps])


def test_the_system_fmu_runs_in_libcosim_and_ecos_as_one_component(built):
    constant = {"speed_reference": 1.0, "load_torque": 0.5}
    steps = 200
    system = System(built["python"])
    try:
        reference = system.run({n: np.full(steps, v) for n, v in constant.items()}, steps)[["MNEKF.T2", "w1"]].to_numpy()
    finally:
        system.close()
    components = {"system": built["python"]}
    libcosim = interop.libcosim_api_run(components, {"system": constant}, [], TS, steps,
                                        {"system": ["MNEKF.T2", "w1"]})
    ecos = interop.ecos_run(TS, steps, {"system": ["MNEKF.T2", "w1"]}, components=components,
                            initial={"system": constant}, connections=[])
    for master, rows in (("libcosim", libcosim), ("ecos", ecos)):
        assert np.abs(np.array(rows["system"]) - reference).max() <= 1e-9, master


def test_a_host_step_that_is_not_a_multiple_of_the_scenario_step_is_refused_with_a_message(built):
    """pythonfmu turns a step that fails into fmi2Discard (its do_step returns only success
    or failure); the message says why."""
    system = System(built["python"])
    try:
        with pytest.raises(FMICallException):
            system.fmu.doStep(0.0, 0.0075)
        assert any("not a multiple" in line for line in system.log), system.log
    finally:
        system.fmu.freeInstance()
        shutil.rmtree(system.directory, ignore_errors=True)


def test_a_missing_inner_fmu_is_an_error_with_a_message(built, tmp_path):
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(built["python"]) as source, zipfile.ZipFile(broken, "w") as target:
        for item in source.infolist():
            if not item.filename.endswith("resources/TwoMassPlant.fmu"):
                target.writestr(item, source.read(item.filename))
    log: list[str] = []
    with pytest.raises(FMICallException):
        Stepper(broken, "broken", log=log)
    assert any("TwoMassPlant.fmu" in line and "not found" in line for line in log), log


@pytest.mark.heavy
def test_a_hundred_cycles_leave_no_temporary_files(built, signals, tmp_path, monkeypatch):
    private = tmp_path / "tmp"  # this test's own temporary folder: what is left there is the FMUs'
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    for _ in range(100):
        system = System(built["python"])
        system.run(signals, 3)
        system.close()
    assert not list(private.iterdir()), sorted(map(str, private.iterdir()))[:5]


def test_pythonfmu_pitfalls(built, signals, tmp_path):
    """A second instantiation after the first was freed; two different pythonfmu FMUs in one
    process (the Python estimator FMU beside the system FMU); two instances side by side."""
    completed = cosim("export-estimator", TEST4, "--kind", "python", "-o", tmp_path / "MNEKFpy.fmu")
    assert completed.returncode == 0, completed.stderr
    first = System(built["python"], "first")
    alone = first.run(signals, 50)
    first.close()  # frees the instance and unloads the library
    second, twin = System(built["python"], "second"), System(built["python"], "twin")
    estimator = Stepper(tmp_path / "MNEKFpy.fmu", "estimator")
    try:
        rows_second, rows_twin = [], []
        for k in range(50):
            for system, rows in ((second, rows_second), (twin, rows_twin)):
                system.fmu.setReal([system.refs[n] for n in EXTERNAL], [float(signals[n][k]) for n in EXTERNAL])
                system.fmu.doStep(k * TS, TS)
                rows.append(system.fmu.getReal([system.refs[n] for n in system.outputs]))
            estimator.set({"me": rows_second[-1][second.outputs.index("me")],
                           "w1": rows_second[-1][second.outputs.index("w1")]})
            estimator.fmu.doStep(k * TS, TS)
        assert np.array_equal(np.array(rows_second), alone.to_numpy())
        assert np.array_equal(np.array(rows_twin), alone.to_numpy())
        assert np.isfinite(estimator.get(["fused.T2"])).all()
    finally:
        second.close()
        twin.close()
        estimator.close()
