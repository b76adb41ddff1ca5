"""The suite's tiers, in one place.

``python -m pytest`` (the README's command) runs the default tier: each behaviour checked once,
in process, on one controller and template. Tests marked ``heavy`` are left out of it and run
once by ``.ci/run`` (its second pass): the same behaviour again over the rest of a grid, the
compiled artefacts built and run per feature (estimator and system FMUs, embedded exports under
QEMU, FMUs rebuilt from Modelica), real processes signalled or clusters started, long studies.
``statistical`` tests (coverage over seeded runs) run once, last.
"""

from __future__ import annotations

from collections.abc import Iterable

import pytest


def axis(values: Iterable, default: Iterable) -> list:
    """The values of one axis of a parametrized grid: those in ``default`` run in every tier,
    the others only in the heavy one (so the default run keeps the grid's corners). A tuple is
    the arguments of one case where several names are parametrized together."""
    default = list(default)
    return [pytest.param(*(v if isinstance(v, tuple) else (v,)), marks=() if v in default else pytest.mark.heavy)
            for v in values]
