"""Shared fixtures: the project's paths and the checked-in FMU."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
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
