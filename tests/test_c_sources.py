"""The C the project ships builds with any C99 compiler and exports only FMI functions."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from conftest import MODELICA, ROOT
from scenario_support import cosim

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("c_sources")

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wvla", "-Werror", "-pedantic-errors"]
CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler on PATH (CI installs gcc)")


def compile_strict(source: Path, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([CC, *STRICT, "-c", str(source), "-o", str(source.with_suffix(".o"))], cwd=cwd,
                          capture_output=True, text=True)


def sources_of(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as archive:
        for name in archive.namelist():
            if name.startswith("sources/"):
                archive.extract(name, folder)
    return folder / "sources"


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict[str, Path]:
    """Beside the checked-in FMUs: the native estimator FMU, an FMI 3.0 and a Model Exchange build."""
    folder = tmp_path_factory.mktemp("exported")
    fmus = {"estimator": folder / "Estimator.fmu", "fmi3": folder / "Plant3.fmu", "me": folder / "PlantME.fmu"}
    commands = {
        "estimator": ["export-estimator", ROOT / "scenarios" / "test4.yaml", "-o", fmus["estimator"]],
        "fmi3": ["build-fmu", "--model", "TwoMassDrive.Plant", "--identifier", "Plant3", "--fmi-version", "3",
                 "-o", fmus["fmi3"], "--modelica-path", MODELICA],
        "me": ["build-fmu", "--model", "TwoMassDrive.Plant", "--identifier", "PlantME", "--interface", "both",
               "-o", fmus["me"], "--modelica-path", MODELICA],
    }
    for name, arguments in commands.items():
        completed = cosim(*arguments)
        assert completed.returncode == 0, (name, completed.stderr)
    return fmus


@needs_cc
def test_the_native_kernel_compiles_as_strict_c99(tmp_path):
    from cosim.export.estimator_fmu import KERNEL_FILES  # what an estimator FMU ships of the kernel

    for name in KERNEL_FILES:
        shutil.copy(ROOT / "estimators" / "native" / name, tmp_path / name)
    completed = compile_strict(tmp_path / "kernel.c", tmp_path)
    assert completed.returncode == 0, completed.stderr


@needs_cc
@pytest.mark.parametrize("int128", [True, False], ids=["with __int128", "without (MSVC's case)"])
def test_the_csv_formatter_compiles_as_strict_c99(tmp_path, int128):
    for name in ("rows.c", "rows.h"):
        shutil.copy(ROOT / "cosim" / "run" / "textformat" / name, tmp_path / name)
    source = tmp_path / "rows.c"
    if not int128:  # the fallback branch: every value through snprintf
        source.write_text(source.read_text().replace("#if defined(__SIZEOF_INT128__)", "#if 0"))
    completed = compile_strict(source, tmp_path)
    assert completed.returncode == 0, completed.stderr


@pytest.mark.heavy
@needs_cc
@pytest.mark.parametrize("which", ["TwoMassDrive", "TwoMassPlant", "TwoMassBench", "TwoMassController", "TwoMassPI",
                                   "AdaptiveController",
                                   "AdaptiveDrive", "SITwoInertias", "estimator", "fmi3", "me"])
def test_every_fmus_sources_compile_as_strict_c99(tmp_path, exported, which):
    fmu = exported.get(which, ROOT / "fmus" / f"{which}.fmu")
    sources = sources_of(fmu, tmp_path)
    completed = compile_strict(sources / "all.c", sources)
    assert completed.returncode == 0, completed.stderr


@pytest.mark.heavy
@pytest.mark.skipif(shutil.which("nm") is None, reason="binutils' nm is not installed")
def test_the_estimator_fmu_exports_only_fmi2_functions(tmp_path, exported):
    with zipfile.ZipFile(exported["estimator"]) as archive:
        binary = next(n for n in archive.namelist() if n.startswith("binaries/linux64/") and n.endswith(".so"))
        archive.extract(binary, tmp_path)
    listed = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / binary)], capture_output=True, text=True,
                            check=True).stdout
    symbols = [line.split()[-1] for line in listed.splitlines() if line.strip()]
    assert symbols and all(s.startswith("fmi2") for s in symbols), [s for s in symbols if not s.startswith("fmi2")]
    assert "fmi2DoStep" in symbols


@pytest.mark.heavy
def test_fmi3_get_and_set_refuse_null_arrays(tmp_path, exported):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    description = read_model_description(str(exported["fmi3"]))
    slave = FMU3Slave(guid=description.guid, unzipDirectory=extract(str(exported["fmi3"]), str(tmp_path / "x")),
                      modelIdentifier="Plant3")
    messages = []
    slave.instantiate(logMessage=lambda env, status, category, message: messages.append(message.decode()))
    try:
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        one = ctypes.c_size_t(1)
        vr = (ctypes.c_uint32 * 1)(description.modelVariables[1].valueReference)
        for function in ("fmi3GetFloat64", "fmi3SetFloat64"):
            call = getattr(slave.dll, function)
            call.restype = ctypes.c_int
            assert call(slave.component, None, one, (ctypes.c_double * 1)(), one) == 3  # fmi3Error
            assert call(slave.component, vr, one, None, one) == 3
        assert "fmi3GetFloat64: the valueReferences array is NULL" in messages
        assert "fmi3SetFloat64: the values array is NULL" in messages
    finally:
        slave.terminate()
        slave.freeInstance()


def test_model_exchange_is_refused_for_a_model_whose_equations_switch(tmp_path):
    """The controller's torque limiter (min/max) would need event indicators."""
    completed = cosim("build-fmu", "--model", "TwoMassDrive.StateController", "--identifier", "C", "--interface",
                      "me", "-o", tmp_path / "C.fmu", "--modelica-path", MODELICA)
    assert completed.returncode == 2 and "switches (max, min)" in completed.stderr, completed.stderr
    assert "--interface cs" in completed.stderr and not (tmp_path / "C.fmu").exists()
