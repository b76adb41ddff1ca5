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


def ci_selections() -> list[str]:
    """The marker expressions of .ci/run's test passes, in order (a pass without ``-m`` runs the
    default tier of pyproject.toml's addopts)."""
    import re
    import shlex
    import tomllib

    def marker_expression(arguments: list[str]) -> str | None:
        return arguments[arguments.index("-m") + 1] if "-m" in arguments else None

    addopts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]["addopts"]
    default = marker_expression(shlex.split(addopts))
    passes = re.findall(r"^python -m pytest\b(.*)$", (ROOT / ".ci" / "run").read_text(), re.MULTILINE)
    return [marker_expression(shlex.split(p)) or default for p in passes]


def selects(expression: str, markers: set[str]) -> bool:
    """pytest's ``-m`` grammar (names, not, and, or, parentheses) on a test's marker names."""
    import re

    tokens = re.findall(r"\(|\)|[A-Za-z_][A-Za-z_0-9]*", expression)
    assert "".join(tokens) == re.sub(r"\s", "", expression), expression
    python = " ".join(t if t in ("(", ")", "not", "and", "or") else str(t in markers) for t in tokens)
    return eval(python, {"__builtins__": {}})  # only True, False and the grammar's words


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Every test is run by one of .ci/run's passes at least: a test whose markers none of them
    selects (say heavy and statistical at once) is refused before anything runs."""
    expressions = ci_selections()
    never = [item.nodeid for item in items
             if not any(selects(e, {m.name for m in item.iter_markers()}) for e in expressions)]
    if never:
        raise pytest.UsageError("no pass of .ci/run runs these tests (their markers): " + ", ".join(never))
