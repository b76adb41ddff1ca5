"""Shared fixtures: the project's paths and the checked-in FMU."""

from __future__ import annotations

import os
import sys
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
    """End the test process without running C exit handlers once a pythonfmu FMU was loaded.

    pythonfmu 0.7.0's library destructor (finalizePythonInterpreter) reads its interpreter
    state after a C++ static destructor freed it (valgrind: an invalid read inside a freed
    block, at exit); after many instantiations in one process this intermittently aborts
    the process at exit with "corrupted double-linked list", after every test has passed
    and reported. It is pythonfmu's, at exit only; the documentation says so. Python's own
    shutdown has run by now; only the C exit handlers are skipped.
    """
    if "pythonfmu" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(int(getattr(config, "_mnekf_exitstatus", 0)))


def pytest_sessionfinish(session, exitstatus):
    session.config._mnekf_exitstatus = exitstatus
