"""The kernel's number type (``estimators/native/real.h``): double for the Python extension and
the estimator FMU, float with ``MNEKF_FLOAT`` for a controller with a single-precision FPU. The
kernel compiles in either without a warning, for the host and for Cortex-M (with Debian's
gcc-arm-none-eabi, which .ci/run installs), calls nothing but memcpy, memset and the maths of
its own number type, and the float kernel follows the double one."""

from __future__ import annotations

import csv
import shutil
import subprocess

import numpy as np
import pytest

from conftest import ROOT

NATIVE = ROOT / "estimators" / "native"
KERNEL = NATIVE / "kernel.c"
WARNINGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wdouble-promotion", "-Werror"]
# a float kernel is compiled so, with any C99 compiler: it has no double literal (real.h), so
# no double arithmetic is left without -fsingle-precision-constant (GCC's alone)
FLOAT = ["-DMNEKF_FLOAT"]
ARM = shutil.which("arm-none-eabi-gcc")
CORTEX_M = {  # name -> flags: the FPU and the number type it computes in
    "M4F float": ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", *FLOAT],
    "M7 double": ["-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard"],
    "M7 float": ["-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard", *FLOAT],
}
MATHS = {"double": {"sqrt", "sin", "cos", "exp", "log"}, "float": {"sqrtf", "sinf", "cosf", "expf", "logf"}}


@pytest.mark.parametrize("number", ["double", "float"])
def test_the_kernel_compiles_without_a_warning_in_either_number_type(tmp_path, number):
    flags = [*WARNINGS, "-Wconversion", *(FLOAT if number == "float" else [])]
    completed = subprocess.run(["cc", *flags, f"-I{NATIVE}", "-c", KERNEL, "-o", tmp_path / "kernel.o"],
                               capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr


@pytest.mark.heavy
@pytest.mark.parametrize("target", CORTEX_M)
def test_for_cortex_m_the_kernel_compiles_and_calls_only_memcpy_memset_and_its_maths(tmp_path, target):
    if ARM is None:
        pytest.skip("the Cortex-M build needs gcc-arm-none-eabi: apt-get install gcc-arm-none-eabi "
                    "libnewlib-arm-none-eabi (as .ci/run does)")
    obj = tmp_path / "kernel.o"
    completed = subprocess.run([ARM, "-mthumb", *CORTEX_M[target], *WARNINGS, "-ffunction-sections", f"-I{NATIVE}",
                                "-c", KERNEL, "-o", obj], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    symbols = subprocess.run([ARM.replace("gcc", "nm"), "--undefined-only", obj], capture_output=True, text=True,
                             check=True).stdout.split()
    called = {s for s in symbols if s != "U"}
    number = "float" if "float" in target else "double"
    # a double routine of the soft-float library (__aeabi_d...) would be double arithmetic the FPU lacks
    assert called <= {"memcpy", "memset"} | MATHS[number], sorted(called - {"memcpy", "memset"} - MATHS[number])


def test_the_float_kernel_follows_the_double_one_on_a_recorded_log(tmp_path):
    """tests/c/float_kernel.c (the template's MNEKF without change detection) on the template's
    bench log, built in both number types: the float T2 within 1e-4 of the double one at the
    end (the accuracy an exported float estimator is to keep), and no divergence in float."""
    with (ROOT / "scenarios" / "data" / "bench_log.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    log = "".join(f"{r['torque_ref_pu']} {r['speed_motor_meas_pu']}\n" for r in rows)
    T2 = {}
    for number in ("double", "float"):
        program = tmp_path / f"kernel_{number}"
        completed = subprocess.run(["cc", *WARNINGS, "-ffp-contract=off", *(FLOAT if number == "float" else []),
                                    f"-I{NATIVE}", ROOT / "tests" / "c" / "float_kernel.c", KERNEL, "-lm",
                                    "-o", program], capture_output=True, text=True)
        assert completed.returncode == 0, completed.stderr
        run = subprocess.run([program], input=log, capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stdout[-200:]
        T2[number] = np.array(run.stdout.split(), dtype=float)
    assert len(T2["float"]) == len(rows)
    assert abs(T2["float"][-1] / T2["double"][-1] - 1) <= 1e-4
    assert abs(T2["double"][-1] / (3 * 0.203) - 1) < 0.02  # and it identified (the log's true T2 is 3 T2N)
