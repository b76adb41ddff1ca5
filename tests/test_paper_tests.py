"""The paper's tests 1-4 on our FMU.

What must hold is asserted: the runs complete, the fused T2 starts where Eq. (14) puts it,
and every claim of the paper gets a computed verdict. Whether a claim holds under our
settings is a finding, not a test: ``cosim paper-tests`` writes the verdicts to
``claims.json``, and ``tests/data/paper_claims.json`` is that table as the documentation reports
it (``paper_claims_slow.json`` for the slow-filter variant). The last test regenerates them, so
a change that alters a verdict or its evidence is noticed, and the table and the documentation are
regenerated with it (``cosim paper-tests [--variant slow]`` then copy its claims.json there).
The identification variant must also identify: test 4's fused T2 within 5 % of the truth from
3 s on (the main job, ``cosim run scenarios/test4.yaml``), and none of its runs is flagged as
untrustworthy, while every slow-filter run is.
"""

from __future__ import annotations

import json

import pytest

from conftest import ROOT
import numpy as np

from cosim.run import run_scenario
from cosim.studies.paper import TESTS, claims, scenario_file

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("paper_tests")

TABLES = {"identification": ROOT / "tests" / "data" / "paper_claims.json",
          "slow": ROOT / "tests" / "data" / "paper_claims_slow.json"}


@pytest.fixture(scope="module", params=list(TABLES))
def variant(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param)
    runs = {test: run_scenario(scenario_file(ROOT / "scenarios", test, request.param), out=out / test, figures=False)
            for test in TESTS}
    return request.param, runs


def test_the_runs_complete_and_the_fused_T2_starts_at_the_mean_of_each_set(variant):
    _, runs = variant
    for test, start in (("test1", 3.5), ("test2", 4.0), ("test3", 3.0), ("test4", 3.5)):
        assert runs[test].complete
        assert runs[test].columns["MNEKF.T2"][0] / 0.203 == pytest.approx(start, rel=1e-12)


def test_the_claims_table_is_the_committed_one(variant):
    name, runs = variant
    verdicts, table = claims(runs), json.loads(TABLES[name].read_text())
    assert [v["claim"] for v in verdicts] == [v["claim"] for v in table]
    assert verdicts == table, f"the verdicts changed: regenerate {TABLES[name].relative_to(ROOT)}"


def test_the_identification_settings_identify_and_the_slow_ones_are_flagged(variant):
    name, runs = variant
    if name == "identification":
        # the documentation: within 3.7 % from 3 s to the end in every test, test 4 within 3.2 % from 2 s
        for test, start, bound in (*((t, 3.0, 0.04) for t in TESTS), ("test4", 2.0, 0.035)):
            columns = runs[test].columns
            late = columns["time"] >= start
            assert np.abs(columns["MNEKF.T2"][late] / columns["T2"][late] - 1).max() < bound, (test, start)
        for test in TESTS:
            assert not [p for p in runs[test].problems if "trusted" in p], (test, runs[test].problems)
    else:
        for test in TESTS:
            assert any("not to be trusted" in p for p in runs[test].problems), test
