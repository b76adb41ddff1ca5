"""Packaging an FMU from its sources: the shared FMI framework's C files, compiling with fmpy's
CMake tooling, and a reproducible zip.

Needs neither rumoca nor sympy: the estimator FMU (``cosim.export.estimator_fmu``) is packaged
here from the native kernel's C, on an installation without the ``modelica`` extra.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

from .errors import ModelError

FRAMEWORK_DIR = Path(__file__).parent / "c"
FRAMEWORK_FILES = (
    "fmi2_framework.c",
    "fmi2_framework.h",
    "fmi2Functions.h",
    "fmi2FunctionTypes.h",
    "fmi2TypesPlatform.h",
)


@contextlib.contextmanager
def _captured_output(log_path: Path):
    """Send the file descriptors 1 and 2 (CMake, the compiler) to a log file."""
    with open(log_path, "w") as log:
        saved = os.dup(1), os.dup(2)
        try:
            os.dup2(log.fileno(), 1)
            os.dup2(log.fileno(), 2)
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def missing_build_tools() -> list[str]:
    """What compiling an FMU needs and this machine's PATH lacks: CMake, a C compiler."""
    missing = [] if shutil.which("cmake") else ["cmake"]
    compilers = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    if os.name != "nt" and not any(shutil.which(c) for c in compilers):
        missing.append("a C compiler (" + ", ".join(compilers) + ")")
    return missing


def compile_binary(unzipdir: Path, extra_flags: str = "") -> None:
    """Compile ``sources/`` into ``binaries/<platform>/`` with fmpy's CMake tooling."""
    from fmpy.build import build_platform_binary

    missing = missing_build_tools()
    if missing:
        raise ModelError(f"compiling an FMU needs CMake and a C compiler; not on PATH: {' and '.join(missing)} "
                         "(Debian: apt-get install cmake gcc). The prebuilt FMUs in fmus/ and the estimator FMU "
                         "of --kind python need neither")

    # The binary needs libm (ceil, pow, fmin, fmax ...): linked, so that it loads into any
    # host process, not only into one that has libm already (a C master, say). No
    # contraction into fused multiply-adds (GCC contracts by default where the target has
    # FMA, aarch64 say): an FMU built here rounds as the checked-in one, and the estimator
    # FMU as the in-process kernel.
    options = {} if os.name == "nt" else {
        "CMAKE_C_STANDARD_LIBRARIES": "-lm",
        "CMAKE_C_FLAGS": " ".join(["-ffp-contract=off", extra_flags]).strip(),
    }
    with tempfile.TemporaryDirectory() as build_dir:
        log_path = Path(build_dir).parent / (Path(build_dir).name + ".log")
        try:
            with _captured_output(log_path):
                build_platform_binary(unzipdir, build_dir=build_dir, cmake_options=options)
        except Exception as exc:
            tail = "\n".join(log_path.read_text(errors="replace").splitlines()[-25:])
            raise ModelError(f"compiling the FMU failed ({exc}):\n{tail}") from None


def write_zip(directory: Path, output: Path) -> None:
    """Zip ``directory`` with sorted entries and a fixed timestamp."""
    output.parent.mkdir(parents=True, exist_ok=True)
    temporary = output.with_suffix(output.suffix + ".part")
    with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(p for p in directory.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(path.relative_to(directory).as_posix(), (1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if path.suffix in (".so", ".dll", ".dylib") else 0o644) << 16
            archive.writestr(info, path.read_bytes())
    temporary.replace(output)


def package_fmu(files: dict[str, str], output: Path, compile: bool = True, extra_flags: str = "") -> Path:
    """Write ``files`` (path in the zip -> text), compile ``sources/`` and zip the FMU."""
    with tempfile.TemporaryDirectory() as work:
        unzipdir = Path(work) / "fmu"
        for name, text in files.items():
            path = unzipdir / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        if compile:
            compile_binary(unzipdir, extra_flags)
        write_zip(unzipdir, Path(output))
    return Path(output)
