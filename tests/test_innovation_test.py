"""The innovation test: a run whose filters' model does not fit the drive is never trusted.

The statistics against independent references (scipy's chi-squared quantiles, seeded white
and correlated sequences), then the test on recordings from the independent simulator of
``synthetic.py`` whose shaft is not the filters' (true Tc 0.6-1.6x the assumed 0.0026 s),
replayed through the untouched template ``scenarios/identify_recording.yaml``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.stats

from conftest import ROOT
from cosim.run import run_scenario
from estimators import MNEKF, NEKF, FilterConfig
from estimators.consistency import ALPHA, MIN_SAMPLES, InnovationMonitor, chi2_mean_quantile
import synthetic
from synthetic import T2N, TC
import tiers

TEMPLATE = ROOT / "scenarios" / "identify_recording.yaml"
BRISK = {"state controller, reversals": ("state", "reversals"), "PI on w1, staircase": ("pi", "staircase")}


@pytest.mark.parametrize("dof", [50, 200, 1000])
@pytest.mark.parametrize("p", [0.999, 0.99999, 1 - 1e-7])
def test_the_chi_squared_bound_is_scipys_quantile(dof, p):
    # Wilson-Hilferty's approximation, as documented: at most 0.5 % above the exact quantile
    exact = scipy.stats.chi2.ppf(p, dof) / dof
    assert exact <= chi2_mean_quantile(p, dof) <= 1.005 * exact


def monitor_of(e: np.ndarray, S: float = 2.5e-6) -> InnovationMonitor:
    """A monitor fed the innovations ``sqrt(S) * e`` with the variance ``S`` (one filter)."""
    monitor = InnovationMonitor(1, 200, 0.005)
    for value in e:
        monitor.add(np.array([np.sqrt(S) * value]), np.array([S]))
    return monitor


def test_white_innovations_of_the_predicted_variance_pass_at_the_stated_rate():
    """800 seeded white Gaussian runs of 8 s: each of the two one-sided tests rejects with
    probability ALPHA = 1e-3, so more than 5 rejections (the 0.9999 quantile of a binomial of
    mean 1.6) would mean a wrong bound."""
    runs, samples = 800, 1600
    rejected = sum(not monitor_of(np.random.default_rng(seed).normal(size=samples)).result().consistent[0]
                   for seed in range(runs))
    assert rejected <= scipy.stats.binom.ppf(0.9999, runs, 2 * ALPHA)


def test_larger_or_correlated_innovations_fail():
    rng = np.random.default_rng(1)
    white = rng.normal(size=1600)
    assert not monitor_of(1.5 * white).result().consistent[0]  # variance 2.25x the predicted one
    ar = np.empty_like(white)  # AR(1) with rho 0.3, scaled to the predicted variance
    ar[0] = white[0]
    for k in range(1, len(white)):
        ar[k] = 0.3 * ar[k - 1] + np.sqrt(1 - 0.09) * white[k]
    test = monitor_of(ar).result()
    assert test.correlation[0] == pytest.approx(0.3, abs=4 / np.sqrt(test.samples))
    assert not test.consistent[0] and test.nis_worst[0] <= test.nis_bound[0]  # the correlation alone says it


def test_the_span_tested_is_the_second_half_since_the_last_restart():
    monitor = InnovationMonitor(1, 200, 0.005, restarts=[600])
    rng = np.random.default_rng(2)
    e = rng.normal(size=1600)
    e[:800] *= 3  # a misfit before, and just after, the restart at sample 600 (window 3)
    for value in e:
        monitor.add(np.array([value]), np.array([1.0]))
    test = monitor.result()
    assert test.windows == 3 and test.samples == 600  # windows 3-7 since the restart, the last three tested
    assert test.consistent[0]
    assert InnovationMonitor(1, 200, 0.005).result() is None  # no window yet: no test


def test_an_excluded_span_is_left_out_sample_by_sample_until_it_is_included_again():
    """A detected change's span (onset to a second after the correction) is left out of the
    test, the samples of its windows outside it kept; a chain of detections found to be a misfit
    is tested again. The spans are named after the samples (``reach`` 1000)."""
    monitor = InnovationMonitor(1, 200, 0.005, reach=1000)
    e = np.random.default_rng(3).normal(size=2400)
    e[1500:1750] *= 4  # the misfit of a change until its correction (in windows 7 and 8)
    for value in e:
        monitor.add(np.array([value]), np.array([1.0]))
    assert not monitor.result().consistent[0]
    monitor.exclude(1700, 1500, 1750)
    test = monitor.result()
    assert test.consistent[0] and (test.windows, test.samples) == (6, 1200 - 250)  # windows 6-11, less the span
    # the sums from the samples themselves: what is left of windows 6-11, and the pairs of it
    # with the sample before left in too (the first pairs with the window before's last)
    kept = np.r_[1200:1500, 1750:2400]
    assert test.nis_mean[0] == pytest.approx(np.mean(e[kept] ** 2), rel=1e-12)
    pairs = kept[np.isin(kept - 1, np.r_[1199, kept])]
    assert test.correlation[0] == pytest.approx(np.sum(e[pairs] * e[pairs - 1]) / np.sum(e[kept] ** 2), rel=1e-12)
    monitor.include(1700)
    assert not monitor.result().consistent[0]


def test_a_window_with_too_few_samples_left_is_not_tested_and_the_bound_is_its_own():
    """A window left with fewer than MIN_SAMPLES samples is dropped; one with more is tested
    against the chi-squared bound of the samples it kept, so a short remnant of large
    innovations is judged on its own degrees of freedom."""
    monitor = InnovationMonitor(1, 200, 0.005, reach=2400)
    e = np.random.default_rng(4).normal(size=2400)
    for value in e:
        monitor.add(np.array([value]), np.array([1.0]))
    monitor.exclude(1, 1200, 1200 + 200 - (MIN_SAMPLES - 1))  # window 6 keeps MIN_SAMPLES - 1
    monitor.exclude(2, 1400, 1400 + 200 - MIN_SAMPLES)  # window 7 keeps MIN_SAMPLES
    test = monitor.result()
    assert (test.windows, test.samples) == (5, 4 * 200 + MIN_SAMPLES)
    nis = [np.mean(e[a:a + 200] ** 2) for a in (1600, 1800, 2000, 2200)] + [np.mean(e[1600 - MIN_SAMPLES:1600] ** 2)]
    ratios = np.array(nis) / chi2_mean_quantile(1 - ALPHA / 5, np.array([200] * 4 + [MIN_SAMPLES]))
    worst = int(np.argmax(ratios))
    assert test.nis_worst[0] == pytest.approx(nis[worst], rel=1e-12)
    assert test.nis_bound[0] == pytest.approx(chi2_mean_quantile(1 - ALPHA / 5, 200 if worst < 4 else MIN_SAMPLES))


def test_spans_behind_the_reach_are_summed_and_forgotten():
    """Windows more than ``reach`` samples old are kept as their sums only, the spans before
    them dropped: an hour of 1 s windows holds a few numbers a window, and the figures are
    those of a monitor that kept every sample."""
    rng = np.random.default_rng(5)
    e = rng.normal(size=(60_000, 2))
    streaming, keeping = InnovationMonitor(2, 200, 0.005, reach=400), InnovationMonitor(2, 200, 0.005, reach=10 ** 9)
    for k in range(len(e)):
        for monitor in (streaming, keeping):
            monitor.add(e[k], np.ones(2))
            if k % 700 == 699:  # a load step found: its window of ten samples before it
                monitor.exclude(-(k + 1), k - 10, k + 1)
    assert len(streaming.excluded) <= 1 and len(streaming._recent) <= 3
    a, b = streaming.result(), keeping.result()
    for field in ("nis_worst", "nis_mean", "nis_bound", "correlation"):
        np.testing.assert_allclose(getattr(a, field), getattr(b, field), rtol=1e-12)
    assert (a.windows, a.samples, a.correlation_bound) == (b.windows, b.samples, b.correlation_bound)


def test_why_no_test_was_made_is_said():
    short = InnovationMonitor(1, 200, 0.005)
    for value in np.random.default_rng(6).normal(size=399):
        short.add(np.array([value]), np.array([1.0]))
    assert short.result() is None and short.untested().startswith("fewer than two 1 s windows")
    covered = InnovationMonitor(1, 200, 0.005, reach=1000)
    for value in np.random.default_rng(7).normal(size=1600):
        covered.add(np.array([value]), np.array([1.0]))
    assert covered.untested() is None
    for start in range(800, 1650, 50):  # a load step every 0.25 s over the second half, 40 samples each
        covered.exclude(-start, start - 40, start + 1)
    assert covered.result() is None and covered.untested().startswith("every 1 s window of the second half")


def recording(tmp_path, T2: float, Tc: float, controller: str, profile: str, seed: int = 5):
    log = tmp_path / "log.csv"
    synthetic.bench_log(T2, 8.0, 1e-3, seed, controller=controller, profile=profile, Tc=Tc).to_csv(log, index=False)
    result = run_scenario(TEMPLATE, [f"plant.recording={log}", f"plant.T2={T2}"], out=tmp_path / "run", figures=False)
    return result, json.loads((tmp_path / "run" / "run.json").read_text())["identification"]


@pytest.mark.parametrize("drive", BRISK, ids=list(BRISK))
@pytest.mark.parametrize("T2_factor", tiers.axis([1.0, 2.5, 4.0], default=[1.0, 4.0]), ids=lambda f: f"T2={f}T2N")
@pytest.mark.parametrize("Tc_factor", tiers.axis([0.6, 0.8, 1.2, 1.6], default=[0.6, 1.6]), ids=lambda f: f"Tc={f}x")
def test_a_wrong_shaft_is_said_and_never_trusted(tmp_path, drive, T2_factor, Tc_factor):
    """The filters assume Tc = 0.0026 s; the drive's shaft is 20-60 % softer or stiffer. T2
    then ends 28-630 % off (the documentation's table) with a small covariance: the run must say
    the model does not fit."""
    result, identification = recording(tmp_path, T2_factor * T2N, Tc_factor * TC, *BRISK[drive])
    innovations = identification["innovations"]
    assert innovations["consistent"] is False
    assert innovations["estimators"]["MNEKF"]["consistent"] is False
    assert identification["trusted"] is False
    said = [w for w in identification["warnings"] if "model does not fit" in w]
    assert len(said) == 1 and "identify: [T2, Tc]" in said[0] and "T1 and Tc" in said[0]
    assert said[0] in result.problems
    assert result.identified[0].endswith("the model does NOT fit the data (innovation test)")


@pytest.mark.parametrize("drive", BRISK, ids=list(BRISK))
@pytest.mark.parametrize("T2_factor", tiers.axis([0.5, 1.0, 2.5, 4.0, 6.5], default=[0.5, 6.5]),
                         ids=lambda f: f"T2={f}T2N")
def test_the_right_shaft_passes(tmp_path, drive, T2_factor):
    result, identification = recording(tmp_path, T2_factor * T2N, TC, *BRISK[drive])
    figures = identification["innovations"]["estimators"]["MNEKF"]
    assert identification["innovations"]["consistent"] is True and figures["consistent"] is True
    assert figures["windows"] == 4 and figures["samples"] == 800  # windows 4-7 of 8 s
    assert result.identified[0].endswith("the model fits the data (innovation test)")


@pytest.mark.heavy
def test_no_false_alarm_on_the_right_shaft_over_profiles_noise_and_loads(tmp_path):
    """54 recordings whose model fits (both controllers, all three profiles, gentle ones too,
    speed noise 1e-4 to 1e-2 pu, T2 0.5, 2 and 6.5 T2N): the test passes on every one. (Measured
    margins: worst NIS 0.78 of its bound, worst correlation -0.01 against +0.11.)"""
    failed = []
    for controller in ("state", "pi"):
        for profile in ("reversals", "staircase", "trapezoid"):
            for noise in (1e-4, 1e-3, 1e-2):
                for factor in (0.5, 2.0, 6.5):
                    folder = tmp_path / f"{controller}-{profile}-{noise}-{factor}"
                    folder.mkdir()
                    log = folder / "log.csv"
                    synthetic.bench_log(factor * T2N, 8.0, noise, 11, controller=controller,
                                        profile=profile).to_csv(log, index=False)
                    run_scenario(TEMPLATE, [f"plant.recording={log}"], out=folder / "run", figures=False)
                    identification = json.loads((folder / "run" / "run.json").read_text())["identification"]
                    if not identification["innovations"]["consistent"]:
                        failed.append((controller, profile, noise, factor,
                                       identification["innovations"]["estimators"]["MNEKF"]))
    assert not failed


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_every_estimator_and_backend_tests_the_same_innovations(backend):
    """The online NEKF and MNEKF on either backend feed the monitor the innovations and
    variances of their own updates: the figures agree with those computed here from the
    numpy NEKF's steps."""
    d, y = synthetic.drive(2 * T2N, 6.0, 1e-3, 4, "state", "reversals", Tc=0.8 * TC)
    config = FilterConfig(R=1e-6)
    reference = NEKF(config, 2 * T2N, backend="numpy")
    nu, S = [], []
    for k in range(len(y)):
        nu.append(y[k] - reference.states[0, 0])  # the prior of the filter, the bank of one
        S.append(reference.covariances[0, 0, 0] + config.R)
        reference.step(d.me[k], y[k])
    e = np.array(nu) / np.sqrt(S)
    tested = e[600:1200]  # windows 3-5 of 6 s, the second half of the six finished ones
    expected_nis = tested.reshape(3, 200).__pow__(2).mean(axis=1).max()
    for estimator in (NEKF(config, 2 * T2N, backend=backend), MNEKF(config, [2 * T2N, 2 * T2N], name="M",
                                                                   backend=backend)):
        out = np.empty(len(estimator.columns))
        write = estimator.row_writer(out)
        for k in range(len(y)):
            write(d.me[k], y[k])
        test = estimator.innovation_test()
        # numpy and C differ by roundings of the same arithmetic: a few ulps of the 1 pu
        # speeds, which an innovation of 1e-3 pu carries as about 1e-12 of itself; 1e-9 leaves
        # three orders of magnitude for their accumulation over the 1200 samples
        assert test.nis_worst == pytest.approx(expected_nis, rel=1e-9)
        assert test.windows == 3 and not test.consistent.any()


def test_an_online_reset_inside_a_window_restarts_the_test_at_its_own_sample():
    """The native online step writes the innovations into the monitor's window itself and
    tells it once a window; a reset between (sample 730, inside the fourth window of 200)
    still restarts the test at its own sample, as on numpy: of the eight windows finished
    by sample 1700, windows 4-7 follow the reset and the last two are tested (counting from
    the window before it, 600, would test three)."""
    d, y = synthetic.drive(2 * T2N, 8.6, 1e-3, 4, "state", "reversals")
    tests = {}
    for backend in ("numpy", "native"):
        estimator = MNEKF(FilterConfig(R=1e-6), [2 * T2N, 1.5 * T2N], name="M", backend=backend)
        for k in range(1700):
            if k == 730:
                estimator.reset([1, 2])
            estimator.step(d.me[k], y[k])
        tests[backend] = estimator.innovation_test()
    for test in tests.values():
        assert test.windows == 2 and test.samples == 400
    # the same arithmetic rounded differently by numpy and C (see the test above)
    np.testing.assert_allclose(tests["native"].nis_worst, tests["numpy"].nis_worst, rtol=1e-9)
    np.testing.assert_allclose(tests["native"].correlation, tests["numpy"].correlation, rtol=1e-9)
