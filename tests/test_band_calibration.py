"""The reported ± band against the final errors of seeded runs it was not calibrated on.

The runs of ``calibration.py`` (the independent simulator; true T2 0.7-5 T2N and, with the
shaft identified, true Tc 0.6-1.6x the assumed; both brisk drives) from seeds other than
the calibration study's (``tests/findings/band_calibration.py``, seeds 5000 on) and the
settledness rule's (9000, 9500). About four minutes on two cores.
"""

from __future__ import annotations

import numpy as np
import pytest

from calibration import coverage, study, walk_of_inv_T2
from cosim.run.trust import UNCERTAIN
from estimators.config import CONSTANTS

SEED = 7000  # not the calibration study's 5000
# a statement about the band over seeded drives, not about one build's rounding: CI's second
# pass (other numerics, .ci/run) leaves it out, the README's test command runs it
pytestmark = pytest.mark.statistical


# the tests of the 200 joint runs share them: one worker runs them all (pytest-xdist)
JOINT_RUNS = pytest.mark.xdist_group("band_calibration")


@pytest.fixture(scope="module")
def joint_runs():
    return study(200, SEED, joint=True, cut=1.0)  # column 7: the verdict without the last 1 s


@JOINT_RUNS
@pytest.mark.parametrize("parameter, columns", [("T2", (0, 1)), ("Tc", (2, 3))])
def test_with_the_shaft_identified_the_band_is_never_too_narrow(joint_runs, parameter, columns):
    """Over the seeded set the 2σ band holds the final error of T2, and of Tc, in at least 90 % of
    the trusted runs, on either drive alone too (a share over both can hide a biased drive: before
    the load's steps were found the PI drive's band held 82 % of T2 at light load); Tc's is
    calibrated, at most 98 % (the calibration study, docs). T2's holds more: its walk is opened
    while the filters converge (estimators.opening), which leaves smaller final errors and the
    band as wide as before (the next test), as T2 alone's is conservative."""
    trusted = joint_runs[:, 4] == 1.0
    assert trusted.sum() >= 0.85 * len(joint_runs)  # the calibration study trusts 92 %
    errors, std = joint_runs[trusted, columns[0]], joint_runs[trusted, columns[1]]
    assert 0.90 <= coverage(errors, std) <= (0.98 if parameter == "Tc" else 1.0)
    for drive in (0, 1):
        kept = trusted & (joint_runs[:, 6] == drive)
        assert coverage(joint_runs[kept, columns[0]], joint_runs[kept, columns[1]]) >= 0.90, drive


@JOINT_RUNS
def test_the_opened_walk_leaves_the_band_as_wide_as_qs_walk(joint_runs):
    """The band is the errors' covariance under Q's walk (estimators.opening), so on these 6 s
    runs, whose opening ended 2 s before, T2's median band is within 10 % of the one the walk of
    Q throughout gives on the same recordings (not narrower: its part of P has not all decayed)."""
    constant = study(200, SEED, joint=True, Q=walk_of_inv_T2(CONSTANTS.value("Q.inv_T2"), joint=True))
    ratio = np.median(joint_runs[:, 1]) / np.median(constant[:, 1])
    assert 1.0 <= ratio <= 1.10, ratio


@JOINT_RUNS
def test_a_run_far_off_is_never_trusted(joint_runs):
    """Never confidently wrong: a trusted run is within the trust check's own limit of its
    band (``UNCERTAIN``, 10 %) of the truth; the runs where a member was lost to a soft-shaft
    solution (T2 off by up to 10x) say they are not to be trusted."""
    trusted = joint_runs[:, 4] == 1.0
    assert np.abs(joint_runs[trusted][:, [0, 2]]).max() < UNCERTAIN


def test_identifying_T2_alone_the_band_holds_at_least_90_percent():
    """The band of T2 alone is conservative (the load's random walk keeps the filters'
    covariance open): it must hold at least 90 %; that it holds every final error, at about 4x
    the RMS error, is the documented finding."""
    runs = study(50, SEED + 500, joint=False)
    trusted = runs[:, 4] == 1.0
    assert trusted.all()
    assert coverage(runs[:, 0], runs[:, 1]) >= 0.90


@JOINT_RUNS
def test_the_verdict_does_not_hang_on_the_last_second(joint_runs):
    """A trusted, settled run stays trusted when its log's last second is left out (a fresh
    estimator over the first 5 s): at least 90 % of the trusted runs here. The rule "moved by
    less than its band over the window" kept 96.1 % of the 853 trusted runs it was checked on,
    so 90 % of about 185 lies 4 standard deviations of a binomial share below it; the trend test
    it replaced (within 1.5 sigma) kept 83.4 % and fails this."""
    trusted = joint_runs[:, 4] == 1.0
    kept = trusted & (joint_runs[:, 7] == 1.0)
    assert kept.sum() >= 0.90 * trusted.sum(), (kept.sum(), trusted.sum())
