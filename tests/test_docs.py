"""The documentation site: built strictly, its scenario-key reference complete."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys

import pytest
from pydantic import BaseModel

from conftest import ROOT
import cosim.scenario.schema as schema

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run


def schema_models():
    return [m for m in vars(schema).values()
            if inspect.isclass(m) and issubclass(m, BaseModel) and m.__module__ == schema.__name__]


def test_every_scenario_key_has_a_description():
    """The reference page is generated from these: a key without one would be a blank cell."""
    described = {m: schema.key_descriptions(m) for m in schema_models()}
    missing = [f"{m.__name__}.{name}" for m in described for name in m.model_fields
               if not described[m].get(name, "").strip()]
    assert not missing, f"give these schema fields an attribute docstring: {missing}"


def test_the_site_builds_strictly_with_every_key_and_command(tmp_path):
    completed = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", tmp_path / "site"],
                               cwd=ROOT, capture_output=True, text=True, env={"NO_MKDOCS_2_WARNING": "1",
                                                                              "PATH": "/usr/bin:/bin"})
    assert completed.returncode == 0, completed.stderr
    published = {p.name for p in (tmp_path / "site").rglob("*")}
    # the site, nothing of its build and not the findings' records (the pages include them)
    assert not published & {"__pycache__", "hooks.py", "findings"}
    roles = re.compile(r":(?:class|func|meth|mod|attr|data|obj|exc):`")  # Sphinx roles the pages would show as typed
    raw = [f"{page.relative_to(tmp_path)}: {m[0]}" for page in (tmp_path / "site").rglob("*.html")
           for m in [roles.search(page.read_text())] if m]
    assert not raw, raw
    keys = (tmp_path / "site" / "reference" / "scenario-keys" / "index.html").read_text()
    assert "stylesheets/extra.css" in keys  # keys whole in the first column, not broken mid-word
    for model in schema_models():
        for name, field in model.model_fields.items():
            assert f"<code>{field.alias or name}</code>" in keys, (model.__name__, name)
    cli = (tmp_path / "site" / "reference" / "cli" / "index.html").read_text()
    for command in ("init", "run", "check", "sweep", "claims", "export-estimator", "build-fmu"):
        assert f"cosim {command}" in cli
    api = (tmp_path / "site" / "reference" / "api" / "index.html").read_text()
    assert "InnovationMonitor" in api and "fused_T2_std" in api
    # every constant of the estimators and the trust checks, with its provenance, from the module that runs it
    import importlib

    sys.path.insert(0, str(ROOT / "docs"))
    from hooks import CONSTANT_MODULES

    estimators_page = (tmp_path / "site" / "estimators" / "index.html").read_text()
    for module in CONSTANT_MODULES:
        table = estimators_page.split(f"<code>{module}.CONSTANTS</code>")[1].split("</table>")[0]
        for constant in importlib.import_module(module).CONSTANTS.values():
            row = re.search(rf"<code>{re.escape(constant.name)}</code></td>\s*<td>([^<]*)</td>\s*<td>[^<]*</td>\s*"
                            rf"<td>{constant.basis}: ", table)
            # the table prints six significant digits (:g): within half a unit of the sixth
            assert row and float(row.group(1)) == pytest.approx(constant.value, rel=5e-6), (module, constant.name)


def test_the_getting_started_page_gives_the_readmes_quick_start():
    """The two places a newcomer starts say the same: the system packages, the two commands and
    what the test tiers are, word for word."""
    def quick_start(text: str) -> str:
        start = text.index("On a fresh machine with Python")
        return text[start:text.index("which the arithmetic cannot change.", start)]

    assert quick_start((ROOT / "docs" / "getting-started.md").read_text()) == quick_start(
        (ROOT / "README.md").read_text())
