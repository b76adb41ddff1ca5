"""A change of the load nobody announces: detected, and the identification corrected at it.

The recordings come from the independent simulator (``synthetic.py``: scipy RK45, the torque
held over each sample) with the load's T2 jumping at a time the estimator is not told,
replayed through the shipped template ``scenarios/identify_recording.yaml`` untouched (it
detects changes by default) or through the estimator's API.
"""

from __future__ import annotations

import html
import json
import shutil

import numpy as np
import pytest
import yaml

from conftest import ROOT
from cosim.run import run_scenario
from cosim.run.trust import followed_changes
from cosim.scenario import ScenarioError, load_scenario
from estimators import IMM, MMAE, MNEKF, NEKF, REOPENED, STOPPED, Change, ChangeDetection, FilterConfig, chains
from estimators import EstimatorConfigError, LoadSteps, Reopening, measurement_noise_variance
from estimators.native import available as native_available
from numerics import assert_agree, assert_fmu_rounds_like_the_kernel, reference_and_bounds, ulp_perturbed
from scenario_support import cosim, write
from test_joint_identification import online_rows
import synthetic
from synthetic import T2N, TC
import tiers

TEMPLATE = ROOT / "scenarios" / "identify_recording.yaml"
DURATION = 16.0
# (controller, T2 before, T2 after in T2N, time of the change): factors x0.4 to x2.5, up
# and down, changes during a transient and at constant speed
JUMPS = {
    "state x0.4 at 8 s": ("state", 2.5, 1.0, 8.0),
    "state x2.5 at 9.3 s": ("state", 0.8, 2.0, 9.3),
    "PI x0.5 at 6.6 s": ("pi", 3.0, 1.5, 6.6),
    "PI x2 at 8 s": ("pi", 1.2, 2.4, 8.0),
    "state x0.7 at 7.4 s": ("state", 3.0, 2.1, 7.4),
    "PI x1.4 at 8.6 s": ("pi", 1.5, 2.1, 8.6),
}
# changes too small to be called within 2.5 s: followed through 1/T2's random walk and, once the
# test sees them, a re-opened covariance (ChangeDetection.reopen)
SMALL_JUMPS = {
    "state x0.9 at 7 s": ("state", 2.0, 1.8, 7.0),
    "PI x1.1 at 8.2 s": ("pi", 3.0, 3.3, 8.2),
    "state x0.88 at 5.05 s": ("state", 2.6, 2.29, 5.05),
    "PI x0.88 at 6.34 s": ("pi", 1.1, 0.97, 6.34),
    "state x1.12 at 7 s": ("state", 1.0, 1.12, 7.0),
}


def log_with_a_jump(path, controller, before, after, at, Tc=TC):
    synthetic.bench_log(before * T2N, DURATION, 1e-3, 5, controller=controller, profile="reversals", Tc=Tc,
                        change=(at, after * T2N)).to_csv(path, index=False)
    return path


def template_run(tmp_path, log, *changes):
    result = run_scenario(TEMPLATE, [f"plant.recording={log}", "plant.columns.T2=T2_s", "plant.T2=null", *changes],
                          out=tmp_path / "run", figures=False)
    return result, json.loads((tmp_path / "run" / "run.json").read_text())["identification"]


@pytest.mark.parametrize("jump", tiers.axis(JUMPS, default=["state x0.4 at 8 s", "PI x2 at 8 s"]))
def test_an_unannounced_change_is_detected_and_T2_found_again(tmp_path, jump):
    controller, before, after, at = JUMPS[jump]
    result, identification = template_run(tmp_path, log_with_a_jump(tmp_path / "log.csv", controller, *JUMPS[jump][1:]))
    time, fused, truth = result.columns["time"], result.columns["MNEKF.T2"], result.columns["T2"]
    error = np.abs(fused / truth - 1)
    assert error[(time >= 0.7) & (time < at)].max() < 0.02
    assert error[time >= at + 2.5].max() < 0.05
    # one change; a large one may take a second correction (ChangeDetection.repeats)
    [change] = identification["changes"]["MNEKF"]
    assert change["confirmed"] and 1 <= len(change["corrections"]) <= 2
    assert change["onset"] <= change["time"] == change["corrections"][0]
    assert all(at <= t <= at + 2.5 for t in change["corrections"])
    # the fused T2 at the onset: the change may have moved it a little before the test saw it
    assert change["T2_before"] == pytest.approx(before * T2N, rel=0.05)
    assert change["T2_after"] == pytest.approx(after * T2N, rel=0.05)
    flagged = time[result.columns["MNEKF.change"] > 0]
    assert list(flagged) == [pytest.approx(t) for t in change["corrections"]]
    assert identification["trusted"], identification["warnings"]
    said = [line for line in result.identified if line.startswith("MNEKF: a change of the load detected at "
                                                                   f"{change['time']:.3f} s")]
    assert len(said) == 1 and html.escape(said[0]) in (tmp_path / "run" / "report.html").read_text()
    assert (f"in 2 corrections (at {change['corrections'][0]:.3f}, {change['corrections'][1]:.3f} s)" in said[0]
            if len(change["corrections"]) == 2 else "corrections" not in said[0])


# a change shortly before one of the recording's load steps (every 2 s from 0.5 s), replayed
# with the load's steps found (filter.load: steps): the load-step test finds the step while the
# change test is still gathering the change's evidence
NEAR_A_LOAD_STEP = {
    "state x0.7 at 8 s, the load steps at 8.5 s": ("state", 2.3, 1.6, 8.0),
    "PI x2 at 10.2 s, the load steps at 10.5 s": ("pi", 1.2, 2.4, 10.2),
}


@pytest.mark.parametrize("jump", NEAR_A_LOAD_STEP, ids=list(NEAR_A_LOAD_STEP))
def test_a_change_just_before_a_load_step_is_detected_with_the_load_steps_found(tmp_path, jump):
    controller, before, after, at = NEAR_A_LOAD_STEP[jump]
    log = log_with_a_jump(tmp_path / "log.csv", controller, before, after, at)
    result, identification = template_run(tmp_path, log, "estimators[0].filter.load=steps")
    time, fused, truth = result.columns["time"], result.columns["MNEKF.T2"], result.columns["T2"]
    error = np.abs(fused / truth - 1)
    assert error[(time >= 0.7) & (time < at)].max() < 0.02
    assert error[time >= at + 2.5].max() < 0.05
    [change] = identification["changes"]["MNEKF"]
    assert change["confirmed"] and all(at <= t <= at + 2.5 for t in change["corrections"])
    assert identification["trusted"], identification["warnings"]


@pytest.mark.parametrize("jump", tiers.axis(SMALL_JUMPS, default=["state x0.9 at 7 s", "PI x1.1 at 8.2 s"]))
def test_a_small_change_is_followed_and_never_detected_early(tmp_path, jump):
    controller, before, after, at = SMALL_JUMPS[jump]
    result, identification = template_run(tmp_path, log_with_a_jump(tmp_path / "log.csv", *SMALL_JUMPS[jump]))
    time, fused, truth = result.columns["time"], result.columns["MNEKF.T2"], result.columns["T2"]
    error = np.abs(fused / truth - 1)
    assert error[(time >= 0.7) & (time < at)].max() < 0.02
    assert error[time >= at + 2.5].max() < 0.05
    # reported either way: called (a detected change) or followed (seen, not called, the
    # covariance of 1/T2 re-opened), within 2.5 s, with the T2 before and after it
    reported = identification["changes"]["MNEKF"] + identification.get("followed", {}).get("MNEKF", [])
    assert len(reported) == 1
    change = reported[0]
    assert at <= change["time"] <= at + 2.5
    assert abs(change["T2_before"] / (before * T2N) - 1) < 0.02 and abs(change["T2_after"] / (after * T2N) - 1) < 0.05
    if "reopenings" in change:  # a followed one: its line in the summary, its samples flagged -1
        assert f"a small change of the load followed from {change['time']:.3f} s" in "\n".join(result.identified)
        flagged = time[result.columns["MNEKF.change"] < 0]
        assert list(flagged) == pytest.approx(change["reopenings"])


def test_a_small_change_late_in_the_run_is_still_being_followed_and_said_so(tmp_path):
    """x1.1 at 14 s of 16 s: too small to be called, followed through the random walk of 1/T2
    and, where the test sees it, a re-opened covariance: at the end T2 is still being followed
    (moving, or its band wide again): not trusted yet, and the run says to record longer."""
    log = log_with_a_jump(tmp_path / "log.csv", "state", 1.0, 1.1, 14.0)
    result, identification = template_run(tmp_path, log)
    assert identification["changes"]["MNEKF"] == [] and identification["trusted"] is False
    said = [w for w in identification["warnings"] if "record longer" in w]
    assert len(said) == 1 and said[0] in result.problems


def test_without_detection_the_change_is_followed_slowly_and_said_unsettled_or_misfit(tmp_path):
    """The same recording with ``changes: off``: the members follow the change only through
    the random walk of 1/T2, tens of percent off 2.5 s after it -- and the run does not
    trust itself."""
    log = log_with_a_jump(tmp_path / "log.csv", *JUMPS["state x0.4 at 8 s"])
    result, identification = template_run(tmp_path, log, "estimators[0].changes=off")
    time, fused, truth = result.columns["time"], result.columns["MNEKF.T2"], result.columns["T2"]
    assert np.abs(fused / truth - 1)[(time >= 10.5) & (time < 11.0)].max() > 0.10
    assert "MNEKF.change" not in result.columns and "changes" not in identification


@pytest.mark.parametrize("jump, identify, load_steps", [
    ("state x0.4 at 8 s", ("T2",), "default"),
    # the other drives, the joint filters and the load's steps: 20-40 s each, in the heavy tier
    pytest.param("PI x2 at 8 s", ("T2",), "default", marks=pytest.mark.heavy),
    pytest.param("state x0.7 at 7.4 s", ("T2", "Tc"), "default", marks=pytest.mark.heavy),
    pytest.param("PI x2 at 10.2 s, the load steps at 10.5 s", ("T2",), LoadSteps(), marks=pytest.mark.heavy)])
def test_numpy_and_native_decide_the_same_samples(jump, identify, load_steps):
    controller, before, after, at = {**JUMPS, **NEAR_A_LOAD_STEP}[jump]
    d, y = synthetic.drive(before * T2N, DURATION, 1e-3, 5, controller, "reversals", change=(at, after * T2N))
    config = FilterConfig(R=measurement_noise_variance(y), identify=identify, load_steps=load_steps)

    def replay(backend, u=d.me, v=y):
        return MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=ChangeDetection(), backend=backend).run(u, v)

    # the kernel mirrors the numpy arithmetic: round-off of the recursion only (as for
    # test_native's replays), also through the signatures and the correction
    runs = {}
    runs["numpy"], bounds = reference_and_bounds(lambda u, v: replay("numpy", u, v), (d.me, y), ("T2",))
    runs["native"] = replay("native")
    for backend in ("numpy", "native"):
        online = MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=ChangeDetection(), backend=backend)
        T2 = np.array([online.step(u, m).T2 for u, m in zip(d.me, y)])
        np.testing.assert_array_equal(T2, runs[backend].T2)  # online and replay: one algorithm
        decisions = runs[backend].changes
        assert [round(c.time / config.Ts) for c in online.changes] == list(np.flatnonzero(decisions > 0))
        assert [round(r.time / config.Ts) for r in online.reopenings] == list(np.flatnonzero(decisions == REOPENED))
    np.testing.assert_array_equal(runs["numpy"].changes, runs["native"].changes)
    detected = time_of(runs["native"].changes, config.Ts)
    assert len(detected) >= 1 and all(at <= t <= at + 2.5 for t in detected)
    assert_agree(runs["native"], runs["numpy"], bounds, jump)


EVERY_RECORDING = {**{name: (*jump, None) for name, jump in {**JUMPS, **SMALL_JUMPS}.items()},
                   **{name: (*jump, LoadSteps()) for name, jump in NEAR_A_LOAD_STEP.items()}}


@pytest.mark.heavy
@pytest.mark.parametrize("jump", EVERY_RECORDING, ids=list(EVERY_RECORDING))
def test_numpy_and_native_decide_the_same_samples_on_every_recording_of_these_tests(jump):
    """Every recording above, replayed with the template's estimator (the load's steps found where
    its test does): the same decisions at the same samples, also on the data moved by one unit in
    the last place (the decisions do not rest on rounding), and T2 within the bound derived from
    the computation."""
    controller, before, after, at, load_steps = EVERY_RECORDING[jump]
    d, y = synthetic.drive(before * T2N, DURATION, 1e-3, 5, controller, "reversals", change=(at, after * T2N))
    config = FilterConfig(R=measurement_noise_variance(y), load_steps=load_steps)

    def replay(backend, u=d.me, v=y):
        return MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=ChangeDetection(), backend=backend).run(u, v)

    runs = {}
    runs["numpy"], bounds = reference_and_bounds(lambda u, v: replay("numpy", u, v), (d.me, y), ("T2",))
    runs["native"] = replay("native")
    np.testing.assert_array_equal(runs["numpy"].changes, runs["native"].changes)
    assert (runs["native"].changes != 0).any()
    rng = np.random.default_rng(1)
    moved = replay("native", ulp_perturbed(d.me, rng), ulp_perturbed(y, rng))
    np.testing.assert_array_equal(moved.changes, runs["native"].changes)
    assert_agree(runs["native"], runs["numpy"], bounds, jump)


def test_a_small_change_is_followed_because_the_covariance_is_reopened():
    """x0.88: with the covariance of 1/T2 re-opened where the test sees it (the default) it
    is never called and T2 is within 5 % 2.5 s after the change; never re-opened (``reopen``
    equal to ``threshold``), it is not called within 2.5 s either (it is, about 3 s after the
    change) and the random walk alone leaves T2 further off, on either backend."""
    controller, before, after, at = SMALL_JUMPS["PI x0.88 at 6.34 s"]
    d, y = synthetic.drive(before * T2N, DURATION, 1e-3, 5, controller, "reversals", change=(at, after * T2N))
    config = FilterConfig(R=measurement_noise_variance(y))
    truth = np.where(d.time < at - 1e-9, before, after) * T2N
    late = d.time >= at + 2.5
    errors = {}
    for reopen in (ChangeDetection().reopen, ChangeDetection().threshold):
        for kind in ("numpy", "native"):
            run = MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=ChangeDetection(reopen=reopen),
                        backend=kind).run(d.me, y)
            errors[reopen, kind] = np.abs(run.T2 / truth - 1)
            called = d.time[run.changes > 0]
            if reopen < ChangeDetection().threshold:
                assert not len(called)  # followed: re-opened (REOPENED), never called
            else:
                assert not np.any(called <= at + 2.5), called  # too small to be called in time
            assert (run.changes == REOPENED).any() == (reopen < ChangeDetection().threshold)
    for backend in ("numpy", "native"):
        reopened, never = errors[ChangeDetection().reopen, backend], errors[ChangeDetection().threshold, backend]
        assert reopened[late].max() < 0.05 < never[late].max()


def test_reopen_is_a_level_below_the_threshold():
    with pytest.raises(EstimatorConfigError, match="reopen"):
        ChangeDetection(reopen=81.0)
    assert ChangeDetection(reopen=80.0).reopen == 80.0  # equal: never


KINDS = {
    "NEKF": lambda config, backend: NEKF(config, 2 * T2N, changes=ChangeDetection(), backend=backend),
    "MMAE": lambda config, backend: MMAE(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=ChangeDetection(),
                                         backend=backend),
    "IMM": lambda config, backend: IMM(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=ChangeDetection(),
                                       backend=backend),
}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("jump", tiers.axis(["state x0.4 at 8 s", "PI x2 at 8 s"], default=["state x0.4 at 8 s"]))
def test_a_single_NEKF_and_the_baselines_detect_the_change_too(kind, jump):
    """The detector works on each filter of a bank and on a single NEKF alike (every member,
    or the only one, over the threshold): the same recordings, the same acceptance."""
    controller, before, after, at = JUMPS[jump]
    d, y = synthetic.drive(before * T2N, DURATION, 1e-3, 5, controller, "reversals", change=(at, after * T2N))
    config = FilterConfig(R=measurement_noise_variance(y))
    run = KINDS[kind](config, "auto").run(d.me, y)
    truth = np.where(d.time < at - 1e-9, before, after) * T2N
    error = np.abs(run.T2 / truth - 1)
    assert error[(d.time >= 0.7) & (d.time < at)].max() < 0.02
    assert error[d.time >= at + 2.5].max() < 0.05
    detected = time_of(run.changes, config.Ts)
    assert 1 <= len(detected) <= 2 and all(at <= t <= at + 2.5 for t in detected)
    assert not (run.changes == STOPPED).any()


@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_a_single_NEKF_decides_the_same_samples_in_numpy_and_in_C_as_a_one_member_MNEKF():
    """An NEKF detecting changes is a one-member detector: numpy and the kernel decide the
    same samples, online and in a replay; natively it computes what a one-member MNEKF
    computes (what the estimator FMU exports for an NEKF)."""
    controller, before, after, at = JUMPS["PI x0.5 at 6.6 s"]
    d, y = synthetic.drive(before * T2N, DURATION, 1e-3, 5, controller, "reversals", change=(at, after * T2N))
    config = FilterConfig(R=measurement_noise_variance(y))
    runs = {}
    runs["numpy"], bounds = reference_and_bounds(lambda u, v: KINDS["NEKF"](config, "numpy").run(u, v), (d.me, y),
                                                 ("T2",))
    runs["native"] = KINDS["NEKF"](config, "native").run(d.me, y)
    np.testing.assert_array_equal(runs["numpy"].changes, runs["native"].changes)
    assert_agree(runs["native"], runs["numpy"], bounds, "NEKF")
    assert len(time_of(runs["native"].changes, config.Ts)) >= 1
    online = KINDS["NEKF"](config, "native")
    T2 = np.array([online.step(u, m).T2 for u, m in zip(d.me, y)])
    np.testing.assert_array_equal(T2, runs["native"].T2)
    assert [round(c.time / config.Ts) for c in online.changes] == list(np.flatnonzero(runs["native"].changes > 0))
    assert [c.confirmed for c in online.changes] == [True] * len(online.changes)
    one = MNEKF(config, [2 * T2N], changes=ChangeDetection(), backend="native").run(d.me, y)
    np.testing.assert_array_equal(one.changes, runs["native"].changes)
    np.testing.assert_array_equal(one.T2, runs["native"].T2)  # weight 1 either way: the same sequence


def time_of(changes: np.ndarray, Ts: float) -> list[float]:
    return list(np.flatnonzero(changes > 0) * Ts)


def test_a_batched_replay_detects_each_run_on_its_own():
    logs = [synthetic.drive(b * T2N, DURATION, 1e-3, 5, "state", "reversals", change=(at, a * T2N))
            for b, a, at in ((2.5, 1.0, 8.0), (1.5, 1.5, 8.0))]
    u = np.stack([d.me for d, _ in logs], axis=1)
    y = np.stack([m for _, m in logs], axis=1)
    estimator = MNEKF(FilterConfig(R=1e-6), [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=ChangeDetection())
    batched = estimator.run(u, y)
    for r in range(2):
        alone = estimator.run(u[:, r], y[:, r])
        np.testing.assert_array_equal(batched.changes[:, r], alone.changes)
        np.testing.assert_array_equal(batched.T2[:, r], alone.T2)
    assert np.count_nonzero(batched.changes[:, 0] > 0) == 1 and not (batched.changes[:, 1] > 0).any()


def test_a_shaft_that_does_not_fit_is_never_trusted_and_its_T2_never_arms_the_test(tmp_path):
    """A Tc 60 % off: T2 is pulled at every transient and never settles, so the change test
    never arms (a jump of 1/T2 would only excuse the misfit); the innovation test sees the
    misfit and names the shaft."""
    log = tmp_path / "log.csv"
    synthetic.bench_log(4.0 * T2N, 8.0, 1e-3, 5, controller="pi", profile="staircase", Tc=1.6 * TC).to_csv(log, index=False)
    result = run_scenario(TEMPLATE, [f"plant.recording={log}", f"plant.T2={4.0 * T2N}"], out=tmp_path / "run",
                          figures=False)
    identification = json.loads((tmp_path / "run" / "run.json").read_text())["identification"]
    assert identification["trusted"] is False and identification["innovations"]["consistent"] is False
    assert identification["changes"]["MNEKF"] == []
    misfit = [w for w in identification["warnings"] if "model does not fit the data" in w]
    assert len(misfit) == 1 and "identify: [T2, Tc]" in misfit[0] and misfit[0] in result.problems


def armed_at(T2: np.ndarray, settings: ChangeDetection, Ts: float, start: int = 0) -> int | None:
    """The sample the change test may arm at by the rule of ``ChangeDetection.settled_within``,
    from the fused T2 after each sample (``T2[k]``), the checks every whole second from
    ``start`` on (the sample the estimator started, or was reset, at: the first check has
    nothing to compare with); None: never."""
    counts = settings.samples(Ts)
    every, need = counts["settled_check"], counts["settled_checks"]
    calm, before = 0, 0.0
    for k in range(start - start % every + every * (start % every > 0), len(T2), every):
        now = T2[k - 1] if k > 0 else 0.0  # the fused T2 of the sample before the check
        calm = calm + 1 if before > 0 and abs(now - before) < settings.settled_within * now else 0
        before = now
        if calm >= need:
            return k
    return None


@pytest.mark.parametrize("backend", ["numpy", "native"] if native_available() else ["numpy"])
def test_the_test_arms_once_T2_has_settled_and_again_only_after_a_reset(backend):
    """No hypothesis is tested before the fused T2 has moved by less than settled_within over
    each of the last settled_for seconds (checked every second), none during the first
    convergence after an announced reset, and the test is armed soon after each."""
    d, y = synthetic.drive(5.9 * T2N, 12.0, 1e-3, 5, "pi", "staircase")
    settings = ChangeDetection()
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"))
    estimator = MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=settings, backend=backend)
    reset_at = int(round(6.0 / config.Ts))
    T2, level = np.zeros(len(y)), np.zeros(len(y))
    for k, (u, m) in enumerate(zip(d.me, y)):
        if k == reset_at:
            estimator.reset([1, 2, 3])
        T2[k] = estimator.step(u, m).T2
        level[k] = estimator.change_statistic
    settle = settings.samples(config.Ts)["settle"]
    first, again = armed_at(T2[:reset_at], settings, config.Ts), armed_at(T2, settings, config.Ts, reset_at)
    assert first is not None and again is not None and first < reset_at < again
    assert not level[:first + settle].any() and level[first + settle:reset_at].any()
    assert not level[reset_at:again + settle].any() and level[again + settle:].any()


def test_a_chain_of_detections_is_a_misfit_and_stops_the_detection():
    """The same misfit with the test armed from the first convergence on (``settled_for`` 0):
    the GLR sees a jump at transient after transient, each correction soon followed by
    another; that chain is no change of the load: the detection stops and the chain's
    changes are unconfirmed."""
    d, y = synthetic.drive(4.0 * T2N, 8.0, 1e-3, 5, "pi", "staircase", Tc=1.6 * TC)
    estimator = MNEKF(FilterConfig(R=measurement_noise_variance(y)), [6.5 * T2N, 2 * T2N, 0.5 * T2N],
                      changes=ChangeDetection(settled_for=0.0))
    for u, m in zip(d.me, y):
        estimator.step(u, m)
    assert estimator.detection_stopped is not None
    chain = [c for c in estimator.changes if estimator.detection_stopped - c.time < 3 * ChangeDetection().confirm]
    assert len(chain) == ChangeDetection().repeats and not any(c.confirmed for c in chain)


def test_a_change_just_before_the_end_is_not_trusted_yet(tmp_path):
    log = log_with_a_jump(tmp_path / "log.csv", "state", 2.5, 1.0, 8.0)
    detected = template_run(tmp_path / "whole", log)[1]["changes"]["MNEKF"][0]["time"]
    _, identification = template_run(tmp_path / "cut", log, f"duration={detected + 0.6}")
    assert [c["time"] for c in identification["changes"]["MNEKF"]] == [pytest.approx(detected)]
    assert identification["trusted"] is False
    assert any("before the end: too little data after it" in w for w in identification["warnings"])


def test_changes_is_detect_or_off():
    scenario, _ = load_scenario(TEMPLATE, ["estimators[0].changes=off"])  # YAML's off is false: read as "off"
    assert scenario.estimators[0].changes == "off"
    with pytest.raises(ScenarioError, match=r"estimators\[0\]\.changes.*'detect' or 'off'"):
        load_scenario(TEMPLATE, ["estimators[0].changes=auto"])


def test_every_estimator_kind_of_a_scenario_detects_unless_told_off():
    for kind in ("NEKF", "MMAE", "IMM"):
        spec = {"name": kind, "type": kind, "initial_T2": "2 T2N" if kind == "NEKF" else ["6.5 T2N", "0.5 T2N"]}
        scenario, _ = load_scenario(TEMPLATE, [f"estimators=[{json.dumps(spec)}]"])
        assert scenario.estimators[0].build(0.005).detects_changes
        scenario, _ = load_scenario(TEMPLATE, [f"estimators=[{json.dumps(dict(spec, changes='off'))}]"])
        assert not scenario.estimators[0].build(0.005).detects_changes


def test_a_followed_change_is_reported_where_T2_moved_and_not_as_a_detected_change_again():
    """Re-openings less than 4 s apart are one small change; it is reported where the fused T2
    moved by more than the band from the onset's T2 to the next change (or the end), and a
    re-opening within 4 s of a detected change's correction is that change followed further."""
    time = np.arange(0, 20.0, 0.005)
    fused = np.where(time < 6.0, 1.0, np.where(time < 13.0, 1.1, 1.102))
    detected = [[Change(time=16.0, onset=15.5, T2_before=1.102)]]
    reopenings = [Reopening(6.5, 1.0), Reopening(7.6, 1.02), Reopening(12.5, 1.1), Reopening(17.5, 1.3)]
    found = followed_changes(reopenings, detected, time, fused, band=0.02)
    # 6.5 and 7.6: one change, T2 1.0 -> 1.1 before the next re-opening (12.5); 12.5: T2 stayed
    # within the band (1.1 -> 1.102 before the detection at 16 s); 17.5: after the detection
    assert found == [{"time": 6.5, "T2_before": 1.0, "T2_after": 1.1, "reopenings": [6.5, 7.6]}]
    assert [c["time"] for c in followed_changes(reopenings, detected, time, fused, band=None)] == [6.5, 12.5]


def test_corrections_within_confirm_of_one_another_are_one_change():
    found = [Change(time=t, onset=t - 0.4, T2_before=1.0) for t in (8.4, 9.1, 14.0, 17.995)]
    grouped = chains(found, ChangeDetection().samples(0.005)["confirm"], 0.005)
    assert [[c.time for c in chain] for chain in grouped] == [[8.4, 9.1], [14.0, 17.995]]
    assert [len(chain) for chain in chains(found[:3], 1, 0.005)] == [1, 1, 1]


def exported_template(tmp_path):
    """The template with the native backend, exported: (its document, its file, the FMU)."""
    document = yaml.safe_load(TEMPLATE.read_text())
    document["estimators"][0]["backend"] = "native"
    shutil.copytree(ROOT / "scenarios" / "data", tmp_path / "data")
    scenario = write(tmp_path / "detect.yaml", document)
    fmu = tmp_path / "Detect.fmu"
    completed = cosim("export-estimator", scenario, "-o", fmu)
    assert completed.returncode == 0, completed.stderr
    return document, scenario, fmu


def stepped_like_the_kernel(scenario, fmu, d, y):
    """The FMU stepped under fmpy on ``d.me``, ``y``: its outputs by name, and its estimator
    columns asserted equal to the in-process estimator's (the detections bit for bit, the numbers
    within the kernel's rounding)."""
    from test_export import Stepper

    loaded, _ = load_scenario(scenario)
    spec = loaded.estimators[0]
    expected = online_rows(spec.build(loaded.step), d.me, y)
    stepper = Stepper(fmu, "detect")
    assert stepper.outputs[-3:] == ["change", "change_onset", "change_T2_before"]
    got = stepper.replay(d.me, y, synthetic.TS)
    columns = got[:, :expected.shape[1]]  # the estimator's columns, .change last; then onset, T2 before
    np.testing.assert_array_equal(columns[:, -1], expected[:, -1])  # the same samples detected
    numpy_spec = spec.model_copy(update={"backend": "numpy"})
    assert_fmu_rounds_like_the_kernel(columns, expected, lambda u, v: numpy_spec.build(loaded.step).run(u, v),
                                      (d.me, y), stepper.outputs)
    return dict(zip(stepper.outputs, got.T)), got, columns


@pytest.mark.heavy
@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_the_estimator_fmu_reopens_for_a_small_change_as_the_in_process_estimator(tmp_path):
    """x0.88, never called: the exported template re-opens the covariance where the kernel
    does (the same numbers), and follows the change within 5 % from 2.5 s after it. As a
    scenario's ``type: FMU`` estimator the change is reported as followed, from its outputs."""
    document, scenario, fmu = exported_template(tmp_path)
    controller, before, after, at = SMALL_JUMPS["PI x0.88 at 6.34 s"]
    d, y = synthetic.drive(before * T2N, DURATION, 1e-3, 5, controller, "reversals", change=(at, after * T2N))
    outputs, got, columns = stepped_like_the_kernel(scenario, fmu, d, y)  # the same samples flagged, -1 too
    assert not (columns[:, -1] > 0).any() and (columns[:, -1] < 0).any()
    assert np.abs(outputs["fused.T2"] / (after * T2N) - 1)[d.time >= at + 2.5].max() < 0.05
    log = log_with_a_jump(tmp_path / "log.csv", controller, before, after, at)
    document["estimators"] = [{"name": "MNEKF", "type": "FMU", "fmu": "Detect.fmu"}]
    document["plant"]["recording"] = str(log)
    completed = cosim("run", write(tmp_path / "fmu.yaml", document), "--no-figures", "--out", tmp_path / "run")
    assert completed.returncode == 0, completed.stderr
    followed = json.loads((tmp_path / "run" / "run.json").read_text())["identification"]["followed"]["MNEKF"]
    k = int(np.flatnonzero(columns[:, -1] < 0)[0])
    assert [c["time"] for c in followed] == [pytest.approx(k * synthetic.TS)]
    assert followed[0]["T2_before"] == got[k, -1]
    assert "a small change of the load followed from" in completed.stdout


@pytest.mark.heavy
@pytest.mark.skipif(not native_available(), reason="the native kernel is not built")
def test_the_estimator_fmu_detects_the_same_change_as_the_in_process_estimator(tmp_path):
    """The template exported (it detects changes): under fmpy, the same samples detected and
    the same numbers, bit for bit with the kernel's flags; within the computation's bound
    under others. As a scenario's ``type: FMU`` estimator its change is reported."""
    document, scenario, fmu = exported_template(tmp_path)
    controller, before, after, at = JUMPS["state x0.4 at 8 s"]
    d, y = synthetic.drive(before * T2N, DURATION, 1e-3, 5, controller, "reversals", change=(at, after * T2N))
    _, got, columns = stepped_like_the_kernel(scenario, fmu, d, y)
    assert np.count_nonzero(columns[:, -1] > 0) == 1
    log = tmp_path / "log.csv"
    log_with_a_jump(log, controller, before, after, at)
    document["estimators"] = [{"name": "MNEKF", "type": "FMU", "fmu": "Detect.fmu"}]
    document["plant"]["recording"] = str(log)
    document["plant"]["columns"]["T2"] = "T2_s"
    del document["plant"]["T2"]
    completed = cosim("run", write(tmp_path / "fmu.yaml", document), "--no-figures", "--out", tmp_path / "run")
    assert completed.returncode == 0, completed.stderr
    changes = json.loads((tmp_path / "run" / "run.json").read_text())["identification"]["changes"]["MNEKF"]
    k = int(np.flatnonzero(columns[:, -1] > 0)[0])
    assert [c["time"] for c in changes] == [pytest.approx(k * synthetic.TS)]
    assert changes[0]["T2_before"] == got[k, -1] and changes[0]["onset"] == pytest.approx(got[k, -2])


def test_the_python_driven_fmu_refuses_detection(tmp_path):
    completed = cosim("export-estimator", TEMPLATE, "--kind", "python", "-o", tmp_path / "p.fmu")
    assert completed.returncode != 0 and not (tmp_path / "p.fmu").exists()
    assert "changes: detect" in completed.stderr and "--kind native" in completed.stderr
    assert "Traceback" not in completed.stderr


# runs without a change for the false alarms: seeds neither half of `changes.py --null-halves`
# (which settled_within was chosen on, and checked on) used
FALSE_ALARM_SEED = 22_000


def detections_without_a_change(i: int) -> int:
    """Run ``i``: T2 drawn from 0.5-6.5 T2N, 16 s on one of the findings' four profiles, T2 and
    Tc identified with the load's steps found (the default there): its detections."""
    rng = np.random.default_rng(FALSE_ALARM_SEED + i)
    controller, profile = synthetic.CONSTANT_T2_DRIVES[i % len(synthetic.CONSTANT_T2_DRIVES)]
    d, y = synthetic.drive(rng.uniform(0.5, 6.5) * T2N, DURATION, 1e-3, FALSE_ALARM_SEED + i, controller, profile)
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"), load_steps=LoadSteps())
    run = MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N], changes=ChangeDetection()).run(d.me, y)
    return int(np.count_nonzero(run.changes > 0))


@pytest.mark.statistical
def test_with_the_shaft_identified_the_change_test_raises_at_most_a_false_alarm_in_two_hours():
    """240 runs of 16 s without a change (1.07 h): at the documented rate of at most 0.5 false
    alarms an hour (0.53 expected) more than 3 detections come with a probability of 0.2 %
    (Poisson); at the rate before the test waited for T2 to settle (4.7-5.1 an hour, 5.3
    expected) at most 3 with 22 %."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        detections = list(pool.map(detections_without_a_change, range(240), chunksize=8))
    assert sum(detections) <= 3, [i for i, n in enumerate(detections) if n]

