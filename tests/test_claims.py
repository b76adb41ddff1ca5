"""The claims map (`cosim claims`, `report: claims`): verdicts computed from the runs."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from cosim.run import run_scenario
from cosim.scenario import ScenarioError, load_scenario
from cosim.studies.claims import holds, margins, study_report
from cosim.studies.claims_search import PAPER, distance, search
from cosim.studies.sweep import run_sweep
from scenario_support import write

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("claims")

BASE = ROOT / "scenarios" / "paper" / "claims_base.yaml"
GRID = ROOT / "scenarios" / "claims72.yaml"


def test_the_claims_hold_on_the_papers_own_numbers():
    """The predicates are the paper's: its own Table 2 and Table 4 satisfy all of them."""
    verdict = holds(margins(PAPER))
    assert verdict == {"table2": True, "table4_third": True, "table4_order": True, "all": True}
    assert distance(PAPER) == 0.0
    slower = {**PAPER, "test3": {**PAPER["test3"], "T2": 3.0e-2}}  # test 3 now above test 4
    assert holds(margins(slower))["table4_order"] is False and holds(margins(slower))["table4_third"] is True


def test_every_estimator_of_a_wildcard_key_is_set():
    scenario, _ = load_scenario(BASE, ["estimators[*].filter.R=0.01", "estimators[*].filter.P0[4]=0.3"])
    assert {e.filter.R for e in scenario.estimators} == {0.01}
    assert {float(e.filter.P0[4]) for e in scenario.estimators} == {0.3}
    with pytest.raises(ScenarioError, match=r"signals: --set: \[\*\] needs a non-empty list here"):
        load_scenario(BASE, ["signals[*].value=1"])


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    out = tmp_path_factory.mktemp("claims72")
    result = run_sweep(GRID, out=out, workers=0)
    return result, study_report(GRID, out), out


def test_the_72_case_grid_gives_the_issue_s_table(grid):
    """The first look at the claims (true T2 x window x R, 72 cases): Table 2 in 10, Table 4's
    third filter in 25, its order in 45, all three in none."""
    result, summary, _ = grid
    assert result.total == 72 and result.failed == 0 and result.path == "replay"
    counts = {claim: summary[claim]["holds_in"] for claim in ("table2", "table4_third", "table4_order", "all")}
    assert counts == {"table2": 10, "table4_third": 25, "table4_order": 45, "all": 0}
    assert summary["figure4"]["holds_in"] == 4
    assert not any(key.startswith("figure5") for key in summary)  # the T2 axis does not span [0.5, 6.5]


def test_the_claims_study_writes_its_page(grid):
    import html

    from cosim.studies.claims import lines

    _, summary, out = grid
    page = (out / "report.html").read_text()
    assert all(html.escape(line) in page for line in lines(summary))
    assert page.count('src="data:image/png;base64,') == (1 if (out / "claims_map.png").is_file() else 0) == 1


@pytest.mark.parametrize("case", [0, 13, 29, 40, 58, 71])
def test_six_cases_of_the_grid_are_reproduced_by_a_full_run(grid, tmp_path, case):
    """A case's verdicts from the sweep's replay equal those of `cosim run` on the same settings."""
    _, _, out = grid
    row = pd.read_csv(out / "claims_map.csv").iloc[case]
    overrides = [f"plant.parameters.T2={row['plant.parameters.T2']}", f"duration={row['duration']}",
                 f"estimators[*].filter.R={row['estimators[*].filter.R']}"]
    result = run_scenario(BASE, overrides, out=tmp_path / "run", figures=False)
    margin = margins(result.absolute)
    for claim, verdict in holds(margin).items():
        assert verdict == bool(row[claim]), claim
        assert margin[claim] == pytest.approx(row[f"{claim}.margin"], rel=1e-12, abs=1e-15)


def test_the_map_counts_what_the_runs_errors_say(tmp_path):
    """The verdicts are computed: on the same grid with two P0 of 1/T2 each count of the map is
    what the rows' errors give, recounted here from sweep.csv."""
    study = {"name": "changed", "base": str(BASE), "report": "claims",
             "axes": {"plant.parameters.T2": ["1 T2N", "3 T2N", "5 T2N"], "estimators[*].filter.R": [0.1, 1.0e-5]},
             "cases": []}
    for P0 in (0.003, 0.3):
        path = write(tmp_path / f"study{P0}.yaml", {**study, "axes": {**study["axes"], "estimators[*].filter.P0[4]": [P0]}})
        run_sweep(path, out=tmp_path / f"out{P0}", workers=0)
        summary = study_report(path, tmp_path / f"out{P0}")
        frame = pd.read_csv(tmp_path / f"out{P0}" / "sweep.csv")
        claims = ("table2", "table4_third", "table4_order")
        expected = dict.fromkeys(claims, 0)
        for _, row in frame.iterrows():
            errors = {c.rsplit(".", 1)[0]: {} for c in frame.columns if c.startswith("test") and c.endswith(".T2")}
            for label in errors:
                errors[label] = {v: row[f"{label}.{v}"] for v in ("w1", "w2", "ms", "mL", "T2")}
            verdicts = holds(margins(errors))
            for claim in claims:
                expected[claim] += verdicts[claim]
        assert {claim: summary[claim]["holds_in"] for claim in claims} == expected



@pytest.mark.heavy
def test_the_search_writes_settings_that_reproduce_what_it_reports(tmp_path):
    """A tiny search (seeded): its best settings, run as the scenario file it writes, give
    the margins and the distance it reports, bit for bit; a rerun finds the same."""
    first = search(BASE, tmp_path / "a", budget=1, popsize=2)
    again = search(BASE, tmp_path / "b", budget=1, popsize=2)
    assert json.dumps({k: v["keys"] for k, v in first.items()}) == json.dumps({k: v["keys"] for k, v in again.items()})
    for name, found in first.items():
        result = run_scenario(found["scenario"], out=tmp_path / f"run_{name}", figures=False)
        assert margins(result.absolute) == found["margins"]
        assert distance(result.absolute) == found["distance_to_paper_log10_rms"]
    assert first["paper_numbers"]["distance_to_paper_log10_rms"] <= first["all_claims"]["distance_to_paper_log10_rms"]
    assert np.isfinite(first["all_claims"]["margins"]["all"])


def test_the_claims_map_from_parquet_parts_is_the_one_from_sweep_csv(grid, tmp_path):
    """The report reads the sweep's rows from its Parquet parts as from its CSV: the same map."""
    import yaml

    _, summary, out = grid
    spec = yaml.safe_load(GRID.read_text())
    spec["base"] = str((GRID.parent / spec["base"]).resolve())
    spec["outputs"] = {**spec.get("outputs", {}), "results": "parquet", "folder": None}
    parts = write(tmp_path / "claims72_parquet.yaml", spec)
    result = run_sweep(parts, out=tmp_path / "parts", workers=0)
    assert result.results.name == "sweep" and not (tmp_path / "parts" / "sweep.csv").exists()
    assert study_report(parts, tmp_path / "parts") == summary
    assert (tmp_path / "parts" / "claims_map.csv").read_bytes() == (out / "claims_map.csv").read_bytes()
