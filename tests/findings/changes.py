"""How change detection does on drives nobody tuned it for: delay, recovery, false alarms.

    python tests/findings/changes.py [--runs N] [--kind NEKF]   # N = 240 on two cores: 4-5 min, MMAE or IMM 9 min
    python tests/findings/changes.py --joint                    # the same, the shaft identified too (identify: [T2, Tc])
    python tests/findings/changes.py --drift                    # T2 drifting slowly instead (2-3 min)
    python tests/findings/changes.py --walk-inv-T2 1e-6         # a trial: another random walk of 1/T2
    python tests/findings/changes.py --load steps               # a trial: T2 alone with the load's steps found
    python tests/findings/changes.py --null                     # the statistic where nothing changed, per configuration
    python tests/findings/changes.py --null-halves              # T2 and Tc: false alarms over 2 x 1,000 runs, with and
                                                                # without the wait for T2 to settle (35-40 min)
    python tests/findings/changes.py --bench                    # on the bench plant, one effect at a time (3 min)

Seeded runs of the independent simulator (``tests/synthetic.py``: scipy RK45, the torque
held over each sample), speed noise 1e-3 pu, 16 s each, replayed with the template's
estimator (``scenarios/identify_recording.yaml``: an MNEKF started at 6.5, 2 and 0.5 T2N,
the default settings, ``R`` read off the measurement, ``changes: detect``; ``--kind`` NEKF: a
single NEKF started at 2 T2N, MMAE or IMM: the baselines with the MNEKF's members; ``--joint``:
the same estimator identifying the shaft too, which the simulated drive's Tc, the assumed one,
does not need):

- **changes**: true T2 drawn from 0.7-5 T2N, at a time drawn from 5-10 s it jumps by a
  factor drawn log-uniformly from x0.4-x2.5 (bounded to 0.5-6.5 T2N), the state controller
  and the PI on w1 alternating, speed reversals every 1.5 s (the brisk profile);
- **no change**: true T2 drawn from 0.5-6.5 T2N on the four profiles of the identification
  tables (reversals and trapezoid under the state controller, staircase and trapezoid under
  the PI), 16 s, for the false alarms;
- **drifts** (``--drift``, instead): T2 drawn from 0.7-5 T2N moves linearly from 4 s by a
  factor drawn log-uniformly from x0.5-x2 over 4-8 s (a load that drifts rather than jumps).

Printed: a table by the size of the change (T2's largest error from 0.7 s to the change, the
first convergence; detected, the delay's median and largest; the runs that report the change
as a small one followed instead (seen, not called: the covariance of 1/T2 re-opened and T2
moved by more than its band), and the runs that report it either way within 2.5 s; T2's
largest error from 2.5 s after the change to the end, the runs within 5 % there; the verdict
at the end as ``cosim run`` gives it: the runs trusted, and of those the runs whose final
error lies inside the reported 2σ band), and the false alarms per hour of the runs without a
change (detections, and small changes reported as followed). Findings, not tests:
``tests/test_change_detection.py`` asserts what must hold.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from estimators import IMM, MMAE, MNEKF, NEKF, ChangeDetection, FilterConfig, measurement_noise_variance  # noqa: E402
from synthetic import CONSTANT_T2_DRIVES, T2N, T2_at, drive  # noqa: E402
from calibration import LOAD_MODELS, coverage, judged_online, trial_walk, walk_of_inv_T2  # noqa: E402

SEED = 9000
DURATION, NOISE = 16.0, 1e-3
INITIAL_T2 = (6.5, 2.0, 0.5)
BINS = ((0.4, 0.6), (0.6, 0.85), (0.85, 1.2), (1.2, 1.7), (1.7, 2.5))


KINDS = {"MNEKF": MNEKF, "MMAE": MMAE, "IMM": IMM}


@dataclass(frozen=True)
class Trial:
    """What is replayed: the estimator that detects (``kind``), whether it identifies the shaft
    too, and for the findings' trials the random walk of 1/T2 (None: the default) and the
    load's model as the scenario key ``filter.load`` names it."""

    kind: str = "MNEKF"
    joint: bool = False
    walk: float | None = None
    load: str = "auto"
    settled_for: float | None = None  # ChangeDetection.settled_for (None: the default)

    def estimator(self, y: np.ndarray):
        """The trial's estimator, R read off the measurement ``y``, ``changes: detect``."""
        config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc") if self.joint else ("T2",),
                              **trial_walk(walk_of_inv_T2(self.walk, self.joint)), load_steps=LOAD_MODELS[self.load])
        detection = ChangeDetection() if self.settled_for is None else ChangeDetection(settled_for=self.settled_for)
        if self.kind == "NEKF":
            return NEKF(config, 2.0 * T2N, changes=detection)
        return KINDS[self.kind](config, [x * T2N for x in INITIAL_T2], changes=detection)

    def title(self) -> str:
        return (f"{self.kind}{', identify: [T2, Tc]' if self.joint else ''}"
                f"{'' if self.walk is None else f', walk of 1/T2 {self.walk:g}'}"
                f"{'' if self.load == 'auto' else f', filter.load: {self.load}'}")


def drawn(i: int) -> tuple[float, float, float, str]:
    """Run ``i`` of the changes: (T2 before and after in T2N, the change's time in s, the controller)."""
    rng = np.random.default_rng(SEED + i)
    before = rng.uniform(0.7, 5.0)
    after = float(np.clip(before * np.exp(rng.uniform(np.log(0.4), np.log(2.5))), 0.5, 6.5))
    return before, after, float(rng.uniform(5.0, 10.0)), ("state", "pi")[i % 2]


def with_change(i: int, trial: Trial) -> tuple:
    """Stepped online as ``cosim run`` steps it and judged at the end as it judges
    (``cosim.run.trust``): the factor, the change's time, the detections after it, the
    detections before it, T2's largest error from 2.5 s after it, whether the run trusts its
    identification, whether its final T2 lies inside the 2σ band it reports, T2's largest
    error from 0.7 s to the change, and the times of the small changes the run reports as
    followed (seen, not called: ``run.json["identification"]["followed"]``)."""
    before, after, at, controller = drawn(i)
    d, y = drive(before * T2N, DURATION, NOISE, SEED + i, controller, "reversals", change=(at, after * T2N))
    estimator = trial.estimator(y)
    online = judged_online(estimator, d.time, d.me, y)
    time, name = d.time, estimator.name
    T2 = online.recorded[:, online.column[f"{name}.T2"]]
    truth = np.where(time < at - 1e-9, before, after) * T2N
    detected = time[online.recorded[:, online.column[f"{name}.change"]] > 0]
    error = np.abs(T2 / truth - 1)
    early_error, late = error[(time >= 0.7) & (time < at)].max(), error[time >= at + 2.5].max()
    final, std = online.verdict.estimates[name]["T2"], online.verdict.estimates[name]["T2_std"]
    inside = std is not None and coverage(np.array([final / (after * T2N) - 1]), np.array([std / final])) == 1.0
    followed = [c["time"] for c in online.verdict.followed.get(name, [])]
    return (after / before, at, detected[detected >= at], int(np.sum(detected < at)), float(late),
            not online.verdict.warnings, inside, float(early_error), followed)


DRIFT_START, DRIFT_BINS = 4.0, ((0.5, 0.8), (0.8, 1.25), (1.25, 2.0))


def with_drift(i: int, trial: Trial) -> tuple:
    """Run ``i`` of the drifts, stepped and judged as ``cosim run`` does: T2 (0.7-5 T2N) moves
    linearly from 4 s by a factor drawn log-uniformly from x0.5-x2 over 4-8 s (a load that
    drifts: a winder's roll, a conveyor filling), reversals every 1.5 s, the state controller
    and the PI alternating. Returned: the factor, T2's largest error during the drift, its
    largest error from 1 s after the drift's end, the detections, the small changes reported
    as followed, whether the run trusts its identification at the end and whether the final
    T2 lies inside its band."""
    rng = np.random.default_rng(SEED + 20_000 + i)
    before = rng.uniform(0.7, 5.0)
    after = float(np.clip(before * np.exp(rng.uniform(np.log(0.5), np.log(2.0))), 0.5, 6.5))
    seconds = float(rng.uniform(4.0, 8.0))
    change = (DRIFT_START, after * T2N, seconds)
    d, y = drive(before * T2N, DURATION, NOISE, SEED + 20_000 + i, ("state", "pi")[i % 2], "reversals", change=change)
    estimator = trial.estimator(y)
    online = judged_online(estimator, d.time, d.me, y)
    name = estimator.name
    T2 = online.recorded[:, online.column[f"{name}.T2"]]
    truth = np.array([T2_at(before * T2N, change, t) for t in d.time])
    error = np.abs(T2 / truth - 1)
    end = DRIFT_START + seconds
    during, late = error[(d.time >= DRIFT_START) & (d.time < end)].max(), error[d.time >= end + 1.0].max()
    final, std = online.verdict.estimates[name]["T2"], online.verdict.estimates[name]["T2_std"]
    inside = std is not None and coverage(np.array([final / (after * T2N) - 1]), np.array([std / final])) == 1.0
    detections = int(np.count_nonzero(online.recorded[:, online.column[f"{name}.change"]] > 0))
    return (after / before, float(during), float(late), detections, len(online.verdict.followed.get(name, [])),
            not online.verdict.warnings, inside)


def drift_table(runs: int, trial: Trial) -> None:
    """The table of ``--drift`` (see :func:`with_drift`)."""
    with ProcessPoolExecutor(2) as pool:
        rows = list(pool.map(with_drift, range(runs), [trial] * runs))
    print(f"{trial.title()}, T2 drifting linearly over 4-8 s from 4 s:")
    print("| drift of T2 | runs | worst error during the drift | median of the worst | "
          "worst error from 1 s after its end | within 5 % there | runs with a change detected / followed "
          "| trusted at the end | band holds |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, (lo, hi) in [*((f"x{lo:g} to x{hi:g}", (lo, hi)) for lo, hi in DRIFT_BINS), ("all", (0.0, np.inf))]:
        kept = [r for r in rows if lo <= r[0] < hi]
        trusted = [r for r in kept if r[5]]
        print(f"| {label} | {len(kept)} | {100 * max(r[1] for r in kept):.1f} % | "
              f"{100 * np.median([r[1] for r in kept]):.1f} % | {100 * max(r[2] for r in kept):.1f} % | "
              f"{sum(r[2] <= 0.05 for r in kept)} | {sum(r[3] > 0 for r in kept)} / {sum(r[4] > 0 for r in kept)} | "
              f"{len(trusted)} | {sum(r[6] for r in trusted)} |")


def without_change(i: int, trial: Trial) -> tuple[int, int, np.ndarray]:
    """Run ``i`` without a change, stepped and judged as ``cosim run`` does: its detections, the
    small changes it reports as followed, and the change test's statistic at every sample (its
    null distribution)."""
    rng = np.random.default_rng(SEED + 10_000 + i)
    controller, profile = CONSTANT_T2_DRIVES[i % len(CONSTANT_T2_DRIVES)]
    d, y = drive(rng.uniform(0.5, 6.5) * T2N, DURATION, NOISE, SEED + 10_000 + i, controller, profile)
    estimator = trial.estimator(y)

    def sample() -> tuple[float, float, float]:
        """The change test's statistic, and the load steps the members found and how many of
        those were ambiguous (the load-step test could not tell them from a jump of 1/T2)."""
        steps = estimator.load_step_state()
        if steps is None:
            return estimator.change_statistic, 0.0, 0.0
        return estimator.change_statistic, steps["found"].sum(), (steps["found"] * steps["ambiguous"]).sum()

    online = judged_online(estimator, d.time, d.me, y, sample=sample)
    flags = online.recorded[:, online.column[f"{estimator.name}.change"]]
    return int(np.count_nonzero(flags > 0)), len(online.verdict.followed.get(estimator.name, [])), online.sampled


NULL_CONFIGURATIONS = {"T2 alone, the load's walk": Trial(load="walk"), "T2 alone, the load's steps found":
                       Trial(load="steps"), "T2 and Tc, the load's steps found": Trial(joint=True, load="steps"),
                       "T2 and Tc, the load's walk": Trial(joint=True, load="walk")}


def null_table(runs: int, kind: str) -> None:
    """The change test's statistic where nothing changed (``--null``), per configuration: the
    runs without a change of the table, the statistic after every sample (the largest, over the
    hypotheses old enough to detect, of the members' smallest); its 99.9 % quantile over the
    samples, the runs' largest values, and the detections at the threshold."""
    threshold = ChangeDetection().threshold
    print(f"{kind}, {runs} runs of {DURATION:g} s without a change (the statistic after every sample; "
          f"threshold {threshold:g}):")
    print("| configuration | 99.9 % of the samples | runs' largest: median / 90 % / largest | runs above the "
          "threshold | false alarms per hour | load steps found (ambiguous) per run |")
    print("|---|---|---|---|---|---|")
    hours = runs * DURATION / 3600
    for title, trial in NULL_CONFIGURATIONS.items():
        trial = Trial(kind, trial.joint, trial.walk, trial.load)
        with ProcessPoolExecutor(2) as pool:
            rows = list(pool.map(without_change, range(runs), [trial] * runs))
        levels = np.concatenate([r[2][:, 0] for r in rows])
        largest = np.array([r[2][:, 0].max() for r in rows])
        found, ambiguous = (sum(r[2][:, j].sum() for r in rows) / runs for j in (1, 2))
        steps = "-" if not found else f"{found:.1f} ({100 * ambiguous / found:.0f} %)"
        print(f"| {title} | {np.quantile(levels, 0.999):.1f} | {np.median(largest):.1f} / "
              f"{np.quantile(largest, 0.9):.1f} / {largest.max():.1f} | {int(np.sum(largest > threshold))} | "
              f"{sum(r[0] for r in rows) / hours:.1f} | {steps} |")


HALVES = {"seeds 0-999 (chosen on)": range(0, 1000), "seeds 1000-1999 (held out)": range(1000, 2000)}


def null_halves_table() -> None:
    """``--null-halves``: the runs without a change of :func:`without_change` (their four
    profiles, T2 0.5-6.5 T2N), T2 and Tc identified with the load's steps found, over the half
    of the seeds ``ChangeDetection.settled_within`` and ``settled_for`` were chosen on and the
    half held out; with the test armed only once T2 has settled (the default) and from the
    first convergence on (``settled_for`` 0)."""
    threshold = ChangeDetection().threshold
    print(f"MNEKF, identify: [T2, Tc], the load's steps found: runs of {DURATION:g} s without a change "
          f"(threshold {threshold:g})")
    print()
    print("| seeds | the test arms | runs | runs detecting a change | detections | false alarms per hour "
          "| runs' largest statistic: median / 99 % / largest | small changes reported as followed |")
    print("|---|---|---|---|---|---|---|---|")
    for half, seeds in HALVES.items():
        for label, settled_for in (("once T2 has settled", None), ("from the first convergence", 0.0)):
            trial = Trial(joint=True, load="steps", settled_for=settled_for)
            with ProcessPoolExecutor(2) as pool:
                rows = list(pool.map(without_change, seeds, [trial] * len(seeds), chunksize=8))
            largest = np.array([r[2][:, 0].max() for r in rows])
            hours = len(rows) * DURATION / 3600
            detections = sum(r[0] for r in rows)
            print(f"| {half} | {label} | {len(rows)} | {sum(r[0] > 0 for r in rows)} | {detections} | "
                  f"{detections / hours:.2f} | {np.median(largest):.1f} / {np.quantile(largest, 0.99):.1f} / "
                  f"{largest.max():.1f} | {sum(r[1] for r in rows)} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=240, help="runs with a change, and as many without")
    parser.add_argument("--kind", choices=("MNEKF", "NEKF", "MMAE", "IMM"), default="MNEKF",
                        help="the estimator that detects (default: the template's MNEKF)")
    parser.add_argument("--joint", action="store_true", help="identify the shaft too (identify: [T2, Tc])")
    parser.add_argument("--walk-inv-T2", type=float, default=None,
                        help="the filters' random walk of 1/T2 (Q, per sample) instead of the default")
    parser.add_argument("--load", choices=tuple(LOAD_MODELS), default="auto",
                        help="the load's model (the scenario key filter.load) instead of the default")
    parser.add_argument("--drift", action="store_true", help="T2 drifting slowly instead of jumping")
    parser.add_argument("--null", action="store_true",
                        help="the change test's statistic where nothing changed, per configuration (its null)")
    parser.add_argument("--bench", action="store_true", help="on the bench plant, one effect at a time")
    parser.add_argument("--null-halves", action="store_true",
                        help="T2 and Tc: false alarms on the seeds the test's wait for T2 to settle was chosen on and "
                             "on held-out ones")
    args = parser.parse_args()
    trial = Trial(args.kind, args.joint, args.walk_inv_T2, args.load)
    if args.bench:
        bench_table()
        return
    if args.null_halves:
        null_halves_table()
        return
    if args.null:
        null_table(args.runs, args.kind)
        return
    if args.drift:
        drift_table(args.runs, trial)
        return
    trials = [trial] * args.runs
    with ProcessPoolExecutor(2) as pool:
        changed = list(pool.map(with_change, range(args.runs), trials))
        alarms = list(pool.map(without_change, range(args.runs), trials))
    print(f"{trial.title()}:")
    print("| change of T2 | runs | worst error, 0.7 s to the change | detected | delay median / largest "
          "| followed, not called | reported within 2.5 s "
          "| worst error from 2.5 s after | within 5 % there | trusted at the end | band holds |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for lo, hi in BINS:
        rows = [c for c in changed if lo <= c[0] < hi]
        if not rows:
            continue
        hits = [c for c in rows if len(c[2])]
        delays = [c[2][0] - c[1] for c in hits]
        delay = f"{np.median(delays):.2f} / {max(delays):.2f} s" if delays else "-"
        trusted = [c for c in rows if c[5]]
        print(f"| x{lo:g} to x{hi:g} | {len(rows)} | {100 * max(c[7] for c in rows):.1f} % | {len(hits)} | {delay} | "
              f"{sum(followed_only(c) for c in rows)} | {sum(reported(c) for c in rows)} | "
              f"{100 * max(c[4] for c in rows):.1f} % | "
              f"{sum(c[4] <= 0.05 for c in rows)} | {len(trusted)} | {sum(c[6] for c in trusted)} |")
    trusted = [c for c in changed if c[5]]
    print(f"| all | {len(changed)} | {100 * max(c[7] for c in changed):.1f} % ({sum(c[7] <= 0.02 for c in changed)} "
          f"within 2 %) | {sum(len(c[2]) > 0 for c in changed)} | | {sum(followed_only(c) for c in changed)} | "
          f"{sum(reported(c) for c in changed)} | {100 * max(c[4] for c in changed):.1f} % | "
          f"{sum(c[4] <= 0.05 for c in changed)} | {len(trusted)} | {sum(c[6] for c in trusted)} ({100 * np.mean([c[6] for c in trusted]):.1f} %) |")
    early = sum(c[3] for c in changed)
    hours = args.runs * DURATION / 3600
    print()
    detections, followed = sum(a[0] for a in alarms), sum(a[1] for a in alarms)
    print(f"False alarms: {detections} in {args.runs} runs without a change ({hours:.2f} h of recording, "
          f"{detections / hours:.1f} per hour), and {followed} small changes reported as followed there; "
          f"{early} detections and {sum(any(t < c[1] for t in c[8]) for c in changed)} followed before the change "
          f"in the {args.runs} runs with one.")


BENCH_CHANGES = (0.5, 2.0)  # the factor T2 changes by at 8 s of a 16 s bench run


def bench_change(case) -> tuple:
    """One bench run with or without a change of T2 (:class:`bench_runs.Case`): the detections
    after the change (times) and before it (count), T2's largest error from 2.5 s after it, and
    whether the run trusts itself at the end."""
    run = case.run()
    time, flags = run["time"], run["change"]
    at = case.change[0] if case.change else np.inf
    detected = time[flags > 0]
    late = time >= at + 2.5
    error = float(np.abs(run["T2"] / run["truth"] - 1)[late].max()) if late.any() else np.nan
    return detected[detected >= at], int(np.sum(detected < at)), error, not run["identification"]["warnings"]


def bench_table() -> None:
    """``--bench``: change detection on the bench plant, one effect at a time (``tests/bench_runs.py``):
    T2 changing by x0.5 and x2 at 8 s, T2 before 1 and 3 T2N, both controllers, 16 s runs; and as
    many runs without a change, for the false alarms."""
    from bench_runs import CONTROLLERS, EFFECTS, Case

    before = (1.0, 3.0)
    changed = [Case(effect, size, controller, T2, 16.0, (8.0, factor)) for effect, sizes in EFFECTS.items()
               for size in range(len(sizes)) for controller in CONTROLLERS for T2 in before for factor in BENCH_CHANGES]
    quiet = [Case(effect, size, controller, T2, 16.0) for effect, sizes in EFFECTS.items()
             for size in range(len(sizes)) for controller in CONTROLLERS for T2 in before]
    with ProcessPoolExecutor(2) as pool:
        results = dict(zip(changed + quiet, pool.map(bench_change, changed + quiet)))
    print("On the bench plant, one effect at a time, the template's estimator (changes: detect): T2 changing by "
          "x0.5 or x2 at 8 s from 1 or 3 T2N under either controller (8 runs), and 4 runs without a change")
    print()
    print("| effect | size | detected within 2.5 s | delay median | worst error from 2.5 s after | within 5 % there "
          "| trusted at the end | detections without a change |")
    print("|---|---|---|---|---|---|---|---|")
    for effect, sizes in EFFECTS.items():
        for size, (label, _) in enumerate(sizes):
            rows = [results[c] for c in changed if (c.effect, c.size) == (effect, size)]
            alarms = sum(len(results[c][0]) + results[c][1] for c in quiet if (c.effect, c.size) == (effect, size))
            delays = [r[0][0] - 8.0 for r in rows if len(r[0]) and r[0][0] <= 10.5]
            print(f"| {effect} | {label or '-'} | {len(delays)} of {len(rows)} | "
                  f"{f'{np.median(delays):.2f} s' if delays else '-'} | {100 * max(r[2] for r in rows):.1f} % | "
                  f"{sum(r[2] <= 0.05 for r in rows)} | {sum(r[3] for r in rows)} | {alarms} |")


def followed_only(c) -> bool:
    """A run with a change that reports it as followed after it and never detects it."""
    return not len(c[2]) and any(t >= c[1] for t in c[8])


def reported(c) -> bool:
    """A run with a change whose first report after it (detected or followed) is within 2.5 s of it."""
    after = [t for t in [*c[2], *c[8]] if t >= c[1]]
    return bool(after) and min(after) <= c[1] + 2.5


if __name__ == "__main__":
    from published import recorded

    with recorded(__file__):
        main()
