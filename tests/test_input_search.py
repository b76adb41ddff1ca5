"""``delay: auto`` and ``torque_lag: auto`` (:mod:`estimators.input_search`): one estimator per
candidate, the likeliest published; what it finds on the bench plant, and what it says when
the data cannot tell."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

import synthetic
from bench_runs import Case
from conftest import ROOT, T2N
from estimators import MNEKF, ChangeDetection, FilterConfig, InputSearch
from estimators.input_search import DELAYS, LAGS
from estimators.results import ESTIMATE_PARTS
from scenario_support import cosim, write
from test_applied_torque import largest_error_from, late

TEMPLATE = ROOT / "scenarios" / "identify.yaml"
MEMBERS = [6.5 * T2N, 2 * T2N, 0.5 * T2N]


def search(delays=DELAYS, lags=(0.0,)):
    def make(delay, lag):
        return MNEKF(FilterConfig(R=1e-6, delay=delay, torque_lag=lag), MEMBERS, changes=ChangeDetection())

    return InputSearch(make, delays, lags, name="MNEKF"), make


def test_the_search_publishes_the_likeliest_candidate_and_replays_as_it_steps():
    d, w1 = synthetic.drive(2 * T2N, 4.0, 1e-3, 3, "pi", "staircase")
    y = late(w1, 2)
    online, make = search()
    estimates, leaders = [], []
    for u, v in zip(d.me, y):
        estimates.append(online.step(u, v))
        leaders.append(online.leader)
    assert online.candidates[online.leader] == (2, 0.0) and online.config.delay == 2
    # from the last hand-over on, what it publishes is that candidate's own run
    since = max([k for k in range(1, len(leaders)) if leaders[k] != leaders[k - 1]], default=0)
    alone = make(2, 0.0).run(d.me, y)
    np.testing.assert_array_equal([e.T2 for e in estimates][since:], alone.T2[since:])
    # a replay is the same search, sample by sample
    replayed, _ = search()
    trajectory = replayed.run(d.me, y)
    for part in ESTIMATE_PARTS:
        np.testing.assert_array_equal(getattr(trajectory, part), np.stack([getattr(e, part) for e in estimates]))
    batched = replayed.run(np.stack([d.me, d.me], axis=1), np.stack([y, w1], axis=1))
    np.testing.assert_array_equal(batched.T2[:, 0], trajectory.T2)
    assert replayed.samples_done == 0  # the replay left its online state alone
    found = online.input_search()
    assert found["delay"] == 2 and found["delay_margin"] > 0


def test_a_candidate_whose_filters_diverge_is_dropped_and_the_others_go_on():
    """A torque of 1e300 at the last sample reaches only the candidate without a delay (the
    others pair that sample's speed with older torques): it diverges, the search goes on."""
    d, w1 = synthetic.drive(2 * T2N, 2.0, 1e-3, 3, "pi", "staircase")
    me = d.me.copy()
    me[-1] = 1e300
    online, _ = search()
    estimates = [online.step(u, v) for u, v in zip(me, late(w1, 1))]
    assert online.input_search()["diverged"] == [[0, 0.0]]
    assert online.candidates[online.leader] != (0, 0.0) and np.isfinite(estimates[-1].T2)


def test_a_run_that_cannot_tell_the_delays_apart_says_so(tmp_path):
    """A drive at rest: every candidate sees the same innovations, no delay is determined."""
    from cosim.run import run_scenario

    out = tmp_path / "run"
    run_scenario(TEMPLATE, ["signals.speed_reference={type: constant, value: 0.0}",
                            "signals.load_torque={type: constant, value: 0.0}", "estimators[0].filter.delay=auto"],
                 out=out, figures=False)
    verdict = json.loads((out / "run.json").read_text())["identification"]
    assert not verdict["trusted"]
    assert any("do not tell the speed's delay" in w for w in verdict["warnings"])
    assert verdict["T2"]["MNEKF"]["searched"]["delay_margin"] < np.log(100)


@pytest.mark.parametrize("setting, expected", [
    ("estimators[0].filter.delay=autoo", "expected a whole number of samples, 'sensor' or 'auto', got 'autoo' "
                                         "(did you mean 'auto'?)"),
    ("estimators[0].filter.torque_lag=aut", "expected a time constant in s or 'auto', got 'aut' (did you mean 'auto'?)"),
])
def test_a_misspelt_auto_is_named_with_the_choices(tmp_path, setting, expected):
    completed = cosim("run", TEMPLATE, "--set", setting, "--out", tmp_path / "run")
    message = completed.stderr.strip()
    assert completed.returncode == 2 and len(message.splitlines()) == 1 and expected in message, message


def test_an_estimator_that_searches_is_not_exported(tmp_path):
    document = yaml.safe_load(TEMPLATE.read_text())
    document["estimators"][0].setdefault("filter", {})["torque_lag"] = "auto"
    scenario = write(tmp_path / "auto.yaml", document)
    (tmp_path / "data").symlink_to(ROOT / "scenarios" / "data")
    completed = cosim("export-estimator", scenario, "-o", tmp_path / "auto.fmu")
    assert completed.returncode == 2 and "Traceback" not in completed.stderr
    assert "torque_lag to the data (auto)" in completed.stderr and not (tmp_path / "auto.fmu").exists()


BENCH_DELAYS, BENCH_LAGS = (1, 2), (0.0, 0.0015, 0.0033)  # none of the lags is a candidate


@pytest.mark.heavy
@pytest.mark.parametrize("delay", BENCH_DELAYS)
@pytest.mark.parametrize("controller", ["state", "PI"])
def test_on_the_bench_the_search_finds_the_delay_exactly_and_the_lag_within_a_fifth(delay, controller):
    """The bench plant, its speed ``delay`` samples late and a current loop of 0, 1.5 or
    3.3 ms, the estimator told neither (``delay: auto``, ``torque_lag: auto``): the delay found
    exactly, the lag within 20 % (no current loop: at most the smallest lag tried), T2 as good as
    with both declared (within 2 % from 4 s, or within a tenth of the declared run's error)."""
    search = ["estimators[0].filter.delay=auto", "estimators[0].filter.torque_lag=auto"]
    for T2 in (1.0, 4.0):
        for Tq in BENCH_LAGS:
            case = Case("none", 0, controller, T2)
            effects = [f"sensors={{w1: {{delay: {delay}}}}}", f"plant.parameters.Tq={Tq}"]
            run = case.run(extra=[*effects, *search])
            declared = case.run(extra=[*effects, f"estimators[0].filter.torque_lag={Tq}"])
            estimate = run["identification"]["T2"]["MNEKF"]
            assert estimate["delay_samples"] == delay, (T2, Tq, estimate["searched"])
            if Tq:
                assert estimate["torque_lag_s"] == pytest.approx(Tq, rel=0.2), (T2, Tq)
            else:
                assert estimate["torque_lag_s"] <= LAGS[1], (T2, estimate["torque_lag_s"])
            error, clean = largest_error_from(run, 4.0), largest_error_from(declared, 4.0)
            assert error <= max(0.02, 1.1 * clean), (T2, Tq, error, clean)
