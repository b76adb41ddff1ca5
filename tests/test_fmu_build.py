"""The exporter and the checked-in FMU (acceptance 1, 3, 7 and the staleness check)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import MODELICA, T2N
from fmu_support import LoggedFMU, run_drive
import tiers

pytest.importorskip("rumoca")

from cosim import cli  # noqa: E402
from cosim.compiler import BuildOptions, build_fmu  # noqa: E402


def reversal_run(path: Path, parameters=None) -> np.ndarray:
    time = np.arange(0, 2001) * 0.005
    w_ref = np.where(time < 0.1, 0.0, np.where(time < 5, 1.0, -1.0))
    m_load = np.where((time >= 2) & (time < 7), 0.8, 0.0)
    fmu = LoggedFMU(path)
    try:
        return run_drive(
            fmu, time, {"wRef": w_ref, "mL": m_load}, ["w1", "w2", "ms", "me"], parameters
        )
    finally:
        fmu.close()


def cosim(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd
    )


PROJECT_FMUS = tuple(identifier for _, identifier in cli.PROJECT_FMUS)  # what `cosim build-fmu` builds


@pytest.mark.parametrize("name", PROJECT_FMUS)
def test_every_project_fmu_validates(project_root, name):
    assert validate_fmu(str(project_root / "fmus" / f"{name}.fmu")) == []


def test_fmpy_validate_reports_no_problems(drive_fmu):
    assert validate_fmu(str(drive_fmu)) == []
    completed = subprocess.run(
        [sys.executable, "-m", "fmpy.cli", "validate", str(drive_fmu)], capture_output=True, text=True
    )
    assert completed.returncode == 0
    assert "No problems found" in completed.stdout


def test_fmu_contents(drive_fmu):
    with zipfile.ZipFile(drive_fmu) as archive:
        names = set(archive.namelist())
        description = archive.read("modelDescription.xml").decode()
    assert {
        "binaries/linux64/TwoMassDrive.so",
        "sources/all.c",
        "sources/model.c",
        "sources/fmi2_framework.c",
        "sources/buildDescription.xml",
        "resources/modelica/TwoMassDrive/package.mo",
        "resources/modelica/TwoMassDrive/Drive.mo",
    } <= names
    assert '<DefaultExperiment startTime="0.0" stopTime="10.0" stepSize="0.005"' in description
    assert '<Unit name="s">' in description
    for name in ("wRef", "mL", "w1", "w2", "ms", "me", "T2", "T2Design"):
        assert f'name="{name}"' in description


@pytest.mark.heavy
def test_rebuild_from_modelica_is_identical(project_root, drive_fmu, tmp_path):
    """The committed FMUs are not stale: `cosim build-fmu` rebuilds all of them from
    modelica/ with the same sources, and the drive gives bit-identical results."""
    completed = cosim("build-fmu", "--modelica-path", str(MODELICA), cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    for fmu in PROJECT_FMUS:
        with zipfile.ZipFile(project_root / "fmus" / f"{fmu}.fmu") as old, zipfile.ZipFile(tmp_path / "fmus" / f"{fmu}.fmu") as new:
            for name in sorted(n for n in old.namelist() if not n.startswith("binaries/")):
                assert old.read(name) == new.read(name), f"{fmu}: {name} differs: run `cosim build-fmu`"
            assert set(old.namelist()) == set(new.namelist())
    rebuilt = tmp_path / "fmus" / "TwoMassDrive.fmu"
    committed = reversal_run(drive_fmu, {"T2": 3 * T2N})
    fresh = reversal_run(rebuilt, {"T2": 3 * T2N})
    assert np.array_equal(committed, fresh)


def test_recompiles_from_its_own_sources(drive_fmu, tmp_path):
    """`fmpy compile` on the FMU without its binary gives identical results (acceptance 3)."""
    source_only = tmp_path / "TwoMassDrive.fmu"
    with zipfile.ZipFile(drive_fmu) as old, zipfile.ZipFile(source_only, "w") as new:
        for info in old.infolist():
            if not info.filename.startswith("binaries/"):
                new.writestr(info, old.read(info.filename))
    completed = subprocess.run(
        [sys.executable, "-m", "fmpy.cli", "compile", str(source_only)], capture_output=True, text=True
    )
    assert completed.returncode == 0, completed.stdout + completed.stderr
    with zipfile.ZipFile(source_only) as archive:
        assert "binaries/linux64/TwoMassDrive.so" in archive.namelist()
    assert np.array_equal(reversal_run(drive_fmu), reversal_run(source_only))


BAD_PACKAGE = """\
within;
package Bad "Models the exporter must refuse"
  model Loop "nonlinear algebraic loop"
    Real x(start = 0, fixed = true);
    Real a;
    Real b;
  equation
    der(x) = -a;
    a = b + x;
    b = sin(a) + 1;
  end Loop;
  model WhenClause
    Real x(start = 1, fixed = true);
    discrete Real y(start = 0);
  equation
    der(x) = -x;
    when x < 0.5 then
      y = pre(y) + 1;
    end when;
  end WhenClause;
  model Delay
    Real x(start = 1, fixed = true);
  equation
    der(x) = -delay(x, 0.1);
  end Delay;
  function f
    input Real u;
    output Real y;
  algorithm
    y := 2*u;
  end f;
  model Call
    Real x(start = 1, fixed = true);
  equation
    der(x) = -f(x);
  end Call;
  model Implicit "solvable only numerically"
    Real x(start = 1, fixed = true);
    Real z;
  equation
    der(x) = -z;
    x = z + exp(z);
  end Implicit;
end Bad;
"""


@pytest.mark.parametrize(
    "model, construct, line",
    [
        ("Loop", "algebraic loop of 2 equations in a, b", 9),
        ("WhenClause", "unsupported construct: when-clause", 17),
        ("Delay", "unsupported construct: built-in delay()", 24),
        ("Call", "unsupported construct: call of function 'f'", 35),
        ("Implicit", "cannot be solved explicitly", 42),
    ],
)
def test_unsupported_models_fail_with_one_line(tmp_path, model, construct, line):
    package = tmp_path / "Bad"
    package.mkdir()
    (package / "package.mo").write_text(BAD_PACKAGE)
    completed = cosim(
        "build-fmu", "--modelica-path", str(tmp_path), "--model", f"Bad.{model}",
        "--output", str(tmp_path / "out.fmu"),
    )
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1, completed.stderr
    assert construct in lines[0]
    assert f"{package / 'package.mo'}:{line}:" in lines[0]
    assert "Traceback" not in completed.stderr
    assert not (tmp_path / "out.fmu").exists()


def test_missing_package_is_a_clear_error(tmp_path):
    completed = cosim("build-fmu", "--modelica-path", str(tmp_path), "--model", "Nope.Drive")
    assert completed.returncode == 2
    assert "package 'Nope' of model 'Nope.Drive' not found" in completed.stderr


def test_supported_continuous_constructs(tmp_path):
    """if-expressions, abs, min/max and sign compile and behave as written."""
    package = tmp_path / "Ok"
    package.mkdir()
    (package / "package.mo").write_text(textwrap.dedent("""\
        within;
        package Ok
          model Switch
            parameter Real k(min = 0) = 2;
            Real x(start = 1, fixed = true);
            output Real y;
          equation
            der(x) = if x > 0.5 then -x else -k*x;
            y = abs(x) + max(x, 0.2) + sign(x - 2);
          end Switch;
        end Ok;
        """))
    path = build_fmu(BuildOptions(model="Ok.Switch", roots=(tmp_path,), output=tmp_path / "s.fmu"))
    assert validate_fmu(str(path)) == []
    fmu = LoggedFMU(path)
    try:
        time = np.arange(0, 401) * 0.005
        y = run_drive(fmu, time, {}, ["y", "x"])
    finally:
        fmu.close()
    x = y[:, 1]
    crossing = np.log(2.0)  # x = exp(-t) reaches 0.5 at ln 2, then decays at rate k
    expected = np.where(time < crossing, np.exp(-time), 0.5 * np.exp(-2 * (time - crossing)))
    assert np.abs(x - expected).max() < 1e-4  # measured 3.0e-5: the RK4 step that holds the switch
    assert np.allclose(y[:, 0], np.abs(x) + np.maximum(x, 0.2) - 1.0)


DLOPEN = r"""
#include <dlfcn.h>
#include <stdio.h>
int main(int argc, char **argv)
{
    for (int i = 1; i < argc; i++) {
        void *library = dlopen(argv[i], RTLD_NOW | RTLD_LOCAL);
        if (library == NULL || dlsym(library, "fmi2Instantiate") == NULL) {
            printf("%s: %s\n", argv[i], dlerror());
            return 1;
        }
    }
    return 0;
}
"""


@pytest.mark.heavy
def test_the_fmu_binaries_load_into_a_c_program_without_libm(project_root, tmp_path):
    """A C master that does not itself link libm loads every project FMU (and an exported
    estimator FMU): the binaries bring their own libm dependency."""
    source = tmp_path / "load.c"
    source.write_text(DLOPEN)
    program = tmp_path / "load"
    subprocess.run(["cc", "-std=c99", str(source), "-o", str(program), "-ldl"], check=True)
    estimator = tmp_path / "MNEKF.fmu"
    completed = subprocess.run([sys.executable, "-m", "cosim.cli", "export-estimator",
                                str(project_root / "scenarios" / "test4.yaml"), "-o", str(estimator)],
                               capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    libraries = []
    for fmu in [*(project_root / "fmus" / f"{name}.fmu" for name in PROJECT_FMUS), estimator]:
        with zipfile.ZipFile(fmu) as archive:
            member = next(n for n in archive.namelist() if n.startswith("binaries/linux64/") and n.endswith(".so"))
            archive.extract(member, tmp_path / fmu.stem)
            libraries.append(str(tmp_path / fmu.stem / member))
    completed = subprocess.run([str(program), *libraries], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stdout


def test_model_structure_declares_the_direct_dependencies(drive_fmu):
    """The torque output follows the reference input directly (the controller is inside):
    a master must order the FMUs accordingly, and reads it here."""
    description = read_model_description(str(drive_fmu))
    outputs = {u.variable.name: {d.name for d in u.dependencies} for u in description.outputs}
    assert outputs["me"] == {"plant.w1", "plant.w2", "plant.ms", "controller.mI", "wRef"}
    assert outputs["w1"] == {"plant.w1"}  # a state: no direct feedthrough
    derivatives = {u.variable.name: {d.name for d in u.dependencies} for u in description.derivatives}
    assert derivatives["der(plant.w2)"] == {"plant.ms", "mL"}  # Eq. (2): T2 dw2/dt = ms - mL


@pytest.mark.parametrize("interface", tiers.axis(["me", "both"], default=["both"]))
def test_our_plant_as_model_exchange_gives_test4s_metrics(project_root, tmp_path, interface):
    """`cosim build-fmu --interface me|both`: the plant integrated by fmpy's CVODE (relative
    tolerance 1e-8) instead of the FMU's RK4 gives test 4's Eq. (15) errors within 1e-4 of
    the committed Co-Simulation FMU's; the Co-Simulation half of a "both" FMU is that FMU."""
    fmu = tmp_path / "TwoMassPlant.fmu"
    completed = cosim("build-fmu", "--model", "TwoMassDrive.Plant", "--identifier", "TwoMassPlant",
                      "--interface", interface, "-o", str(fmu), "--modelica-path", str(MODELICA))
    assert completed.returncode == 0, completed.stderr
    assert validate_fmu(str(fmu)) == []
    description = read_model_description(str(fmu))
    assert description.modelExchange is not None and (description.coSimulation is not None) == (interface == "both")
    from cosim.run import run_scenario

    scenario = project_root / "scenarios" / "test4.yaml"
    reference = run_scenario(scenario, out=tmp_path / "cs", figures=False)
    me = run_scenario(scenario, [f"plant.fmu={fmu}", "plant.interface=model-exchange",
                                 "plant.solver={relative_tolerance: 1.0e-8, max_step: 0.001}"], out=tmp_path / "me",
                      figures=False)
    status = (tmp_path / "me" / "run.json").read_text()
    assert '"interface": "model-exchange"' in status
    for variable, value in reference.absolute["MNEKF"].items():
        assert me.absolute["MNEKF"][variable] == pytest.approx(value, rel=1e-4), variable
    assert np.abs(me.columns["w1"] - reference.columns["w1"]).max() < 1e-5
    if interface == "both":
        cs = run_scenario(scenario, [f"plant.fmu={fmu}", "plant.interface=co-simulation"], out=tmp_path / "cs2",
                          figures=False)
        assert np.array_equal(cs.columns["w1"], reference.columns["w1"])


def test_our_plant_as_fmi3_co_simulation_gives_test4_bit_for_bit(project_root, tmp_path):
    """`cosim build-fmu --fmi-version 3`: the FMI 3.0 adapter over the same framework. It
    validates, fmpy simulates it, every FMI 3.0 function it does not provide refuses with a
    message, and test 4 on it is bit for bit test 4 on the FMI 2.0 FMU."""
    fmu = tmp_path / "TwoMassPlant.fmu"
    completed = cosim("build-fmu", "--model", "TwoMassDrive.Plant", "--identifier", "TwoMassPlant",
                      "--fmi-version", "3", "-o", str(fmu), "--modelica-path", str(MODELICA))
    assert completed.returncode == 0, completed.stderr
    assert validate_fmu(str(fmu)) == []
    description = read_model_description(str(fmu))
    assert description.fmiVersion == "3.0" and description.coSimulation is not None
    assert any(v.name == "time" and v.causality == "independent" for v in description.modelVariables)
    from fmpy import simulate_fmu

    result = simulate_fmu(str(fmu), start_values={"T2": 0.406}, input=np.array(
        [(0.0, 1.0, 0.0), (1.0, 1.0, 0.0)], dtype=[("time", float), ("me", float), ("mL", float)]),
        output=["w1", "w2"], stop_time=1.0, output_interval=0.005)
    assert result["w1"][-1] > 1.0  # a unit torque for 1 s accelerates T1 + T2 = 0.609 s to 1.64 pu
    from cosim.run import run_scenario

    scenario = project_root / "scenarios" / "test4.yaml"
    reference = run_scenario(scenario, out=tmp_path / "fmi2", figures=False)
    fmi3 = run_scenario(scenario, [f"plant.fmu={fmu}"], out=tmp_path / "fmi3", figures=False)
    assert '"fmi_version": "3.0"' in (tmp_path / "fmi3" / "run.json").read_text()
    for name in ("w1", "w2", "ms", "me", "MNEKF.T2"):
        assert np.array_equal(fmi3.columns[name], reference.columns[name]), name
    # what the FMU does not provide refuses with a message (an FMI 3.0 importer may call it)
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    messages = []
    slave = FMU3Slave(guid=description.guid, unzipDirectory=extract(str(fmu)), modelIdentifier="TwoMassPlant")
    slave.instantiate(logMessage=lambda env, status, category, message: messages.append(message.decode()))
    with pytest.raises(Exception):
        slave.enterEventMode()
    assert "fmi3EnterEventMode is not provided by this FMU" in messages
    slave.freeInstance()


@pytest.mark.parametrize("name", PROJECT_FMUS)
def test_a_communication_point_that_is_not_the_fmus_time_is_refused(project_root, name, tmp_path):
    """NaN, a point ahead and a point behind the FMU's time: fmi2Error with a message; the
    FMU's own time is accepted (every project FMU: the one framework)."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    path = project_root / "fmus" / f"{name}.fmu"
    description = read_model_description(str(path))
    step = description.defaultExperiment.stepSize if description.defaultExperiment else None
    step = float(step or 0.005)
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(path), str(tmp_path / "fmu")),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="probe")
    fmu.instantiate(loggingOn=True)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, step)
        for point in (float("nan"), 5.0, 0.0):
            with pytest.raises(FMICallException):
                fmu.doStep(point, step)
        fmu.doStep(step, step)  # the FMU's own time still steps
    finally:
        fmu.terminate()
        fmu.freeInstance()
