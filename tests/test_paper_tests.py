"""The paper's tests 1-4 on our FMU (acceptance 2 of the master issue).

What the paper claims, and what these scenarios give (see the README):
- test 1: each internal NEKF's errors are 1.8-2.5 x the MNEKF's for all five variables.
  Ours: 1.66-8.7 x, every one >= 1.5 x.
- tests 2-4: a third filter lowers the MNEKF's T2 error, test 3 < test 4 < test 2 < test 1.
  Ours: the order test 3 < test 4 < test 2 holds; only test 3 (third filter at 2 T2N,
  next to the true T2) is below test 1, tests 4 and 2 are above it. Recorded below.
"""

from __future__ import annotations

import pytest

from conftest import ROOT
from cosim.run.metrics import VARIABLES
from cosim.run import run_scenario


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return {
        test: run_scenario(ROOT / "scenarios" / f"{test}.yaml", out=out / test, figures=False)
        for test in ("test1", "test2", "test3", "test4")
    }


def test_test1_every_internal_filter_is_at_least_one_and_a_half_times_worse(runs):
    absolute = runs["test1"].absolute
    for member in ("MNEKF.NEKF1", "MNEKF.NEKF2"):
        for variable in VARIABLES:
            ratio = absolute[member][variable] / absolute["MNEKF"][variable]
            assert ratio >= 1.5, (member, variable, ratio)


def test_fused_T2_starts_at_the_papers_values(runs):
    for test, start in (("test1", 3.5), ("test2", 4.0), ("test3", 3.0), ("test4", 3.5)):
        assert runs[test].columns["MNEKF.T2"][0] / 0.203 == pytest.approx(start, rel=1e-12)


def test_tests_2_to_4_order_of_the_T2_error(runs, record_property):
    dT2 = {test: run.absolute["MNEKF"]["T2"] for test, run in runs.items()}
    record_property("dT2_over_T2N", dT2)
    # the paper's order among the three-filter tests holds
    assert dT2["test3"] < dT2["test4"] < dT2["test2"]
    # test 3 improves on test 1, as in the paper ...
    assert dT2["test3"] < dT2["test1"]
    # ... but with these settings tests 4 and 2 do not (the paper has 79 % and 87 %):
    # recorded here so that a change that alters it is noticed and the README updated
    assert dT2["test4"] > dT2["test1"] and dT2["test2"] > dT2["test1"]
