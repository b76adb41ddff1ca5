"""The paper's tests 1-4 on our FMU.

What must hold is asserted: the runs complete, the fused T2 starts where Eq. (14) puts it,
and every claim of the paper gets a computed verdict. Whether a claim holds under our
settings is a finding, not a test: ``cosim paper-tests`` writes the verdicts to
``claims.json``, and ``tests/data/paper_claims.json`` is that table as the README reports
it. The last test regenerates it, so a change that alters a verdict or its evidence is
noticed, and the table and the README are regenerated with it
(``cosim paper-tests --out results/paper-tests`` then copy its claims.json there).
"""

from __future__ import annotations

import json

import pytest

from conftest import ROOT
from cosim.run import run_scenario
from cosim.studies.paper import claims

TABLE = ROOT / "tests" / "data" / "paper_claims.json"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return {
        test: run_scenario(ROOT / "scenarios" / f"{test}.yaml", out=out / test, figures=False)
        for test in ("test1", "test2", "test3", "test4")
    }


def test_the_runs_complete_and_the_fused_T2_starts_at_the_mean_of_each_set(runs):
    for test, start in (("test1", 3.5), ("test2", 4.0), ("test3", 3.0), ("test4", 3.5)):
        assert runs[test].complete
        assert runs[test].columns["MNEKF.T2"][0] / 0.203 == pytest.approx(start, rel=1e-12)


def test_the_claims_table_is_the_committed_one(runs):
    verdicts = claims(runs)
    assert [v["claim"] for v in verdicts] == [v["claim"] for v in json.loads(TABLE.read_text())]
    assert verdicts == json.loads(TABLE.read_text()), "the verdicts changed: regenerate tests/data/paper_claims.json"
