"""The suite's tiers: every test runs in one of CI's passes (conftest refuses one that none
selects); the check reads the passes' ``-m`` expressions as pytest does."""

from __future__ import annotations

import itertools

import pytest
from _pytest.mark.expression import Expression  # pytest's own reading of -m, as the reference

from conftest import ci_selections, selects

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run

MARKERS = ("heavy", "statistical", "numerics_free", "xdist_group")


def test_ci_has_the_default_pass_a_heavy_pass_and_a_statistical_pass():
    expressions = ci_selections()
    for markers, wanted in (((), "default"), (("heavy",), "heavy"), (("statistical",), "statistical"),
                            (("heavy", "numerics_free"), "heavy numerics-free")):
        assert any(selects(e, set(markers)) for e in expressions), wanted
    # the README's command (the first pass) leaves the heavy and statistical tiers out
    assert not selects(expressions[0], {"heavy"}) and not selects(expressions[0], {"statistical"})


@pytest.mark.parametrize("expression", ["not heavy and not statistical", "statistical",
                                        "not statistical and (heavy or not numerics_free)", "heavy or (not x)"])
def test_the_expressions_are_read_as_pytest_reads_them(expression):
    for n in range(len(MARKERS) + 1):
        for markers in itertools.combinations(MARKERS, n):
            assert selects(expression, set(markers)) == Expression.compile(expression).evaluate(
                lambda name, **_: name in markers), (expression, markers)
