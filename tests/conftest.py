"""Shared fixtures: the project's paths and the checked-in FMU."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def hiding(module: str) -> str:
    """Python source that makes ``import module`` fail in the interpreter that runs it: the
    prelude of a script run as an install without that compiled extension."""
    return f"""
import importlib.abc, sys
class Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == {module!r}:
            raise ImportError("hidden by the test")
sys.meta_path.insert(0, Hide())
"""
FMU = ROOT / "fmus" / "TwoMassDrive.fmu"
MODELICA = ROOT / "modelica"
T2N = 0.203


@pytest.fixture(scope="session")
def project_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def drive_fmu() -> Path:
    assert FMU.exists(), "fmus/TwoMassDrive.fmu is missing; run `cosim build-fmu`"
    return FMU


def pytest_unconfigure(config):
    """Before the test process exits, let every PythonFMU library it loaded drop its static
    interpreter state, as ``cosim`` does when it frees such an FMU
    (``cosim.fmi.cosimulation.release_embedded_python``): the tests also drive PythonFMU
    FMUs through fmpy directly, and without this glibc's exit releases a freed block a
    second time, which on some heaps aborts the process after every test has passed."""
    from fmu_support import release_loaded_pythonfmu

    release_loaded_pythonfmu()


def pytest_collection_modifyitems(config, items):
    """A heavy test is run only by .ci/run's numerics pass, which leaves out the numerics-free
    ones: a test that were both would never run."""
    both = [item.nodeid for item in items
            if item.get_closest_marker("numerics_free") and item.get_closest_marker("heavy")]
    if both:
        raise pytest.UsageError("marked both heavy and numerics_free (CI would never run them): " + ", ".join(both))
