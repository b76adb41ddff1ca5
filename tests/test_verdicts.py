"""The verdict as a classifier on brisk profiles, on recordings of other seeds than the study's.

``tests/findings/verdicts.py`` measures the verdict over null and misfit recordings of brisk and
gentle profiles (the documentation's "The verdict as a classifier"). What holds there on the
brisk profiles is asserted here, on 24 null and 24 misfit recordings of another seed, each in
the study's three modes (about a minute and a half on two cores). Of the gentle profiles, what the
shaft check (estimators.ShaftCheck) holds there is asserted: a wrong shaft, unseen by the
innovation test, is not trusted with T2 alone. The rest is not: there the verdict trusts other
misfits it cannot see (the study's finding).
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "findings"))

from cosim.run.trust import UNCERTAIN  # noqa: E402
from verdicts import MODES, drawn, judged  # noqa: E402

SEED = 47_000  # not the study's
pytestmark = pytest.mark.statistical


@pytest.fixture(scope="module")
def brisk():
    """(case, per mode (misfit, trusted, error, band)) for the brisk cases of 48 indices a set."""
    cases = [case for misfit in (False, True) for i in range(48) if not (case := drawn(i, misfit, SEED)).gentle]
    with ProcessPoolExecutor(2) as pool:
        return list(zip(cases, pool.map(judged, cases, chunksize=2)))


def test_on_brisk_profiles_the_right_model_is_trusted_in_every_mode(brisk):
    """Where the model is the drive's, at least 90 % of the runs are trusted in each mode (the
    issue's aim for the null set; the study's brisk null runs are all trusted)."""
    for m, mode in enumerate(MODES):
        null = [rows[m] for case, rows in brisk if not rows[m][0]]
        assert sum(r[1] for r in null) >= 0.9 * len(null), mode.name


def test_on_brisk_profiles_no_misfit_is_trusted_beyond_the_checks_own_limit(brisk):
    """A trusted run is never further off than the trust check's own limit of its band
    (``UNCERTAIN``, 10 %), whatever the drive's misfit: the innovation test sees a wrong Tc, T1,
    torque gain or an unannounced change where the speed changes briskly (the study's largest
    trusted error there, a T1 5 % off under a load stepping every 1.1 s, 7.7 %)."""
    for m, mode in enumerate(MODES):
        trusted = [abs(rows[m][2]) for case, rows in brisk if rows[m][1]]
        assert max(trusted, default=0.0) < UNCERTAIN, mode.name
    far_off = [r for case, rows in brisk for r in rows if r[0] and abs(r[2]) > UNCERTAIN]
    assert len(far_off) >= 10  # not vacuous: misfits that leave T2 that far off are there, and refused


@pytest.fixture(scope="module")
def gentle_wrong_shaft():
    """(case, per mode (misfit, trusted, error, band)) for the gentle cases with a Tc 25-30 %
    off of 96 indices of the misfit set."""
    cases = [case for i in range(96) if (case := drawn(i, True, SEED)).gentle and case.misfit == "Tc"]
    with ProcessPoolExecutor(2) as pool:
        return list(zip(cases, pool.map(judged, cases, chunksize=2)))


def test_on_gentle_profiles_a_wrong_shaft_is_not_trusted_with_T2_alone(gentle_wrong_shaft):
    """The study's confidently wrong runs with T2 alone were, first of all, a shaft 25-30 % off on
    gentle profiles (14-16 of the held-out half before the shaft check): the copy on the
    shaft nearer the drive's explains the data about as well, its T2 outside the band, and
    the run is not trusted, outside its band or not."""
    assert len(gentle_wrong_shaft) >= 10
    for m, mode in enumerate(MODES):
        if "Tc" in mode.identify:
            continue
        trusted = [case.index for case, rows in gentle_wrong_shaft if rows[m][1]]
        assert not trusted, (mode.name, trusted)
