"""How well the default filter settings identify T2 on recordings nobody tuned them for.

    python tests/findings/identification.py      # prints the documentation's three tables (about 3 min)
    python tests/findings/identification.py --joint-search   # the random walks tried for the third (5 min)
    python tests/findings/identification.py --joint-seeds    # the third table's drives over 20 noise seeds (1-2 min)
    python tests/findings/identification.py --joint-gentle   # identify: [T2, Tc] on the gentle profiles (1-2 min)
    python tests/findings/identification.py --joint-seeds --walk-inv-T2 1e-6   # either, another walk of 1/T2 (constant)
    python tests/findings/identification.py --bench          # the bench plant, one effect at a time (2 min)
    python tests/findings/identification.py --steady-load    # load steps found where the load is held (1 min)
    python tests/findings/identification.py --input-search   # delay: auto and torque_lag: auto on the bench (3 min)
    python tests/findings/identification.py --motor          # identify: [T1, T2, Tc] and [T1, T2] on the bench (1 min)
    python tests/findings/identification.py --motor-seeds    # its ringing drives over 10 noise seeds (1 min)
    python tests/findings/identification.py --opening-search # the walk of 1/T2 opened, over its duration (2 min)
    python tests/findings/identification.py --opening-check  # the chosen opening on other seeds (2 min)

Four bench-like runs from the independent simulator ``tests/synthetic.py`` (scipy RK45 at
rtol 1e-10, the torque held over each sample), speed noise 1e-3 pu, 8 s each, replayed
with the template's estimator (``scenarios/identify_recording.yaml``: an MNEKF started at
6.5, 2 and 0.5 T2N, the default settings of ``estimators.FilterConfig``, R read off the
measurement by ``estimators.measurement_noise_variance``):

- ``reversals, state controller``: the project's state controller, step reversals +/-1 pu
  every 1.5 s, load 0.6 / 0.2 pu alternating every 2 s from 0.5 s;
- ``staircase, PI on w1``: a PI speed controller on the measured motor speed (the noise
  inside the loop), speed steps of different sizes every 1.2 s, a load switched on (0.7 pu)
  at 1 s, off at 2.5 s, on (0.4 pu) at 4.5 s;
- ``trapezoid, state controller`` and ``trapezoid, PI on w1``: one ramp to 0.8 pu, a ramp to
  -0.5 pu at 3 s and back at 5.5 s, the same on/off load, each load step at constant speed.

Each cell: the largest |T2 / T2_true - 1| from 0.5 s after the first speed transient to the
end, the final error, and the final two standard deviations the run reports
(``estimators.fused_T2_std``: the members' posterior covariances combined for the fused
estimate); a cell whose two standard deviations exceed the run's limit
(``cosim.run.trust.UNCERTAIN``, 10 %) is marked "warned": the run says the data do not
determine T2.

The second table: a shaft that is not the filters' (true Tc 0.6-1.6x the assumed 0.0026 s,
true T2 1, 2.5 and 4 T2N, the two brisk drives), replayed through the template itself
(``cosim.run.run_scenario``). Each cell: the final error of T2, the band the run reports and
the verdict of the innovation test (``fits`` / ``NOT``: the run says the model does not fit
and does not trust the identification).

The third table: the same recordings replayed with ``identify: [T2, Tc]`` (the template
with ``--set "estimators[0].identify=[T2, Tc]"``): each cell the final errors of T2 and of
Tc, the largest errors of both from 4 s to the end, and the innovation test's verdict.

With ``--joint-seeds``: the third table draws one noise sequence (seed 5) for every cell, and
one sequence can flatter or spoil a drive (the PI drive's noise is inside its loop, so it
shapes the trajectory too). The same drives with Tc 0.6, 1 and 1.6x the assumed, each over
the noise seeds 5-24: per cell the median and the worst over the seeds of the largest error
of T2 from 4 s, how many stay within 2 % from 4 s, the median final error of T2, how many runs
are trusted, how many of those end outside the band they report, and the largest final error
of a trusted run.

With ``--joint-gentle``: the shaft identified on the gentle profiles, where the errors come
from too little information rather than from noise (both trapezoid drives, true T2 0.5-6.5
T2N, true Tc 0.6, 1 and 1.6x the assumed, noise seeds 5 and 6; the template's MNEKF stepped
online and judged as ``cosim.run.trust`` judges it): how many runs are trusted and, among
those, how their final errors compare with the band they report.

With ``--motor``: the bench plant (``tests/bench_runs.py``, every effect off, both controllers,
true T2 0.5-4 T2N) with a motor 0.85 or 1.15x and a shaft 0.6 or 1.6x what the filters
assume, replayed with ``identify: [T1, T2, Tc]``, with ``[T1, T2]`` on the filters' shaft, and
``[T1, T2]`` with the load a random walk; beside each run the same drive identified taking T1
as given. Per run the largest errors of T2, T1 and Tc from 6 s, the final errors, T2's band
and the verdict.

With ``--opening-search``: identifying T2 and Tc, the walk of 1/T2 at 1e-6 throughout (the
default before the band was calibrated), at Q's 1e-7 throughout (``filter.walk: constant``) and
opened (``estimators.opening``) for 0.5-3 s and narrowed over as long again, on the runs the
opening's duration was chosen on: the bench plant (both controllers, T2 0.5-4 T2N, Tc 0.6, 1
and 1.6x) and the independent simulator's recordings of the four profiles (T2 1, 2.5 and 4
T2N, the same shafts, noise seeds 5-8), through the template. Per walk: T2's largest error from
0.5 s after the first transient (worst and median over the runs) and how many runs it leaves
worse than the walk of 1e-6 by more than 0.1 point, the largest errors of T2 and Tc from 2 s,
the RMS final error, the median final band and the runs trusted. With ``--opening-check``: the
default against 1e-6 and 1e-7 throughout on the seeds 9-12, identifying T2 and Tc, and T2 alone
(the first table's T2) against 1e-6.

The last line: how the band compares with the errors where the model fits, over 96 seeded
runs (true T2 drawn from 0.7-5 T2N, the two brisk drives alternating, 6 s each): the share
of runs whose final error lies inside the reported 2 sigma, and the median ratio of the
band to the RMS final error.

Findings, not tests: tests/test_identification.py and tests/test_innovation_test.py assert
what must hold.
"""

from __future__ import annotations

import json
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.run import run_scenario  # noqa: E402
from cosim.run.trust import UNCERTAIN  # noqa: E402
from estimators import MNEKF, FilterConfig, fused_T2_std, measurement_noise_variance  # noqa: E402
from calibration import trial_walk, walk_of_inv_T2  # noqa: E402
from estimators.config import CONSTANTS  # noqa: E402
from estimators.two_mass_model import INV_T2  # noqa: E402
from synthetic import T2N, TC, bench_log, drive  # noqa: E402

TEMPLATE = Path(__file__).resolve().parents[2] / "scenarios" / "identify_recording.yaml"

TRUE_T2 = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.5)
INITIAL_T2 = (6.5, 2.0, 0.5)
NOISE, DURATION = 1e-3, 8.0
PROFILES = {  # name -> (controller, profile, the first speed transient in s)
    "reversals, state controller": ("state", "reversals", 0.05),
    "staircase, PI on w1": ("pi", "staircase", 0.1),
    "trapezoid, state controller": ("state", "trapezoid", 0.2),
    "trapezoid, PI on w1": ("pi", "trapezoid", 0.2),
}


def case(profile: str, factor: float) -> tuple[float, float, float]:
    """(largest error after the first transient, final error, final 2 sigma), relative."""
    controller, reference, first = PROFILES[profile]
    d, y = drive(factor * T2N, DURATION, NOISE, 7 if controller == "state" else 3, controller, reference)
    r = MNEKF(FilterConfig(R=measurement_noise_variance(y)), [x * T2N for x in INITIAL_T2]).run(d.me, y)
    error = r.T2 / (factor * T2N) - 1
    x4 = r.members[-1, :, 4]
    std = fused_T2_std(np.sqrt(r.P_diag[-1, :, 4]) / x4**2, r.weights[-1])
    return float(np.abs(error[d.time >= first + 0.5]).max()), float(error[-1]), 2 * std / r.T2[-1]


WRONG_SHAFT_T2 = (1.0, 2.5, 4.0)
TC_FACTORS = (0.6, 0.8, 0.9, 1.0, 1.1, 1.2, 1.6)


def template_run(controller: str, profile: str, T2_factor: float, Tc_factor: float, changes=(), seed: int = 5):
    """The template replayed on the recording (noise ``seed``) of a shaft of ``Tc_factor`` x TC
    with the scenario ``changes`` (``--set``): its columns and ``run.json["identification"]``."""
    T2, Tc = T2_factor * T2N, Tc_factor * TC
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "log.csv"
        bench_log(T2, DURATION, NOISE, seed, controller=controller, profile=profile, Tc=Tc).to_csv(log, index=False)
        changes = [f"plant.recording={log}", f"plant.T2={T2}", *changes]
        result = run_scenario(TEMPLATE, changes, out=Path(folder) / "run", figures=False)
        identification = json.loads((Path(folder) / "run" / "run.json").read_text())["identification"]
    return result.columns, identification


def worst_from_4s(columns: dict, T2_factor: float, Tc_factor: float) -> tuple[float, float]:
    """The largest relative errors of the fused T2 and Tc from 4 s to the end."""
    late = columns["time"] >= 4.0
    return (float(np.abs(columns["MNEKF.T2"][late] / (T2_factor * T2N) - 1).max()),
            float(np.abs(columns["MNEKF.Tc"][late] / (Tc_factor * TC) - 1).max()))


def wrong_shaft(controller: str, profile: str, T2_factor: float, Tc_factor: float, joint: bool = False) -> str:
    """One cell of the second (or, ``joint``, the third) table: the template's run on a shaft
    of ``Tc_factor`` x TC."""
    columns, identification = template_run(controller, profile, T2_factor, Tc_factor, [JOINT] if joint else [])
    estimate = identification["T2"]["MNEKF"]
    test = identification["innovations"]["estimators"].get("MNEKF")  # None: too little data after a detected change
    verdict = ("fits" if test["consistent"] else "NOT") if test else ("untested" if not identification["trusted"] else "?")
    if not joint:
        return f"{estimate['error_percent']:+.1f} % ± {200 * estimate['T2_std'] / estimate['T2']:.1f} % {verdict}"
    worst_T2, worst_Tc = worst_from_4s(columns, T2_factor, Tc_factor)
    Tc_final = 100 * (identification["Tc"]["MNEKF"]["Tc"] / (Tc_factor * TC) - 1)
    return (f"{estimate['error_percent']:+.1f} / {Tc_final:+.1f} % (≤ {100 * worst_T2:.1f} / {100 * worst_Tc:.1f} %) "
            f"{verdict}")


JOINT = "estimators[0].identify=[T2, Tc]"
CONSTANT_WALK = "estimators[0].filter.walk=constant"
# the random walks of a joint identification tried one at a time (the defaults, estimators.config:
# 1e-8, 1e-8, 1e-5, 1e-3, 1e-7, 1e-2 for w1, w2, ms, mL, 1/T2, psi)
JOINT_SEARCH = {"the defaults": None, "1/T2: 1e-8": (4, 1e-8), "1/T2: 1e-6": (4, 1e-6), "1/T2: 3e-6": (4, 3e-6),
                "psi: 1e-3": (5, 1e-3), "psi: 1e-1": (5, 1e-1), "mL: 1e-5": (3, 1e-5), "mL: 1e-4": (3, 1e-4),
                "mL: 3e-4": (3, 3e-4), "mL: 3e-3": (3, 3e-3),
                "ms: 1e-6": (2, 1e-6), "ms: 1e-4": (2, 1e-4)}


def Q_setting(Q) -> list[str]:
    """The template's ``--set`` of the filters' Q (its diagonal ``Q``; None: the defaults, nothing
    set); where it changes the walk of 1/T2, that walk constant (the trial is of that walk)."""
    if Q is None:
        return []
    constant = [CONSTANT_WALK] if Q[INV_T2] != CONSTANTS.value("Q.inv_T2") else []
    return [f"estimators[0].filter.Q=[{', '.join(f'{q:g}' for q in Q)}]", *constant]


def joint_search_cell(args) -> tuple[float, float]:
    change, (controller, profile, T2_factor, Tc_factor) = args
    columns, _ = template_run(controller, profile, T2_factor, Tc_factor, [JOINT, *change])
    return worst_from_4s(columns, T2_factor, Tc_factor)


def joint_search() -> None:
    """Whether other random walks bring the joint identification's T2 within 2 % from 4 s:
    the third table's 42 recordings replayed with each setting of :data:`JOINT_SEARCH`."""
    from concurrent.futures import ProcessPoolExecutor

    from estimators.config import DEFAULT_Q_JOINT

    cells = [(controller, reference, f, g) for controller, reference, _ in
             [v for v in PROFILES.values() if v[1] != "trapezoid"] for f in WRONG_SHAFT_T2 for g in TC_FACTORS]
    print("| Q changed (the rest the defaults) | worst error of T2 from 4 s | recordings within 2 % | worst error of Tc "
          "from 4 s |")
    print("|---|---|---|---|")
    with ProcessPoolExecutor(2) as pool:
        for name, change in JOINT_SEARCH.items():
            Q = list(DEFAULT_Q_JOINT)
            if change is not None:
                Q[change[0]] = change[1]
            worst = np.array(list(pool.map(joint_search_cell, [(Q_setting(Q), c) for c in cells])))
            print(f"| {name} | {100 * worst[:, 0].max():.1f} % | {int(np.sum(worst[:, 0] <= 0.02))} of {len(cells)} | "
                  f"{100 * worst[:, 1].max():.1f} % |")


SEEDS = range(5, 25)
SEED_TC_FACTORS = (0.6, 1.0, 1.6)


def joint_seed_run(args) -> tuple[float, float, float, float]:
    """(largest error of T2 from 4 s, final error, final 2 sigma, 1.0 where trusted) of one
    joint replay; ``args`` the drive, T2 and Tc factors, the noise seed and Q (None: the
    defaults)."""
    controller, profile, T2_factor, Tc_factor, seed, Q = args
    columns, identification = template_run(controller, profile, T2_factor, Tc_factor, [JOINT, *Q_setting(Q)], seed)
    estimate = identification["T2"]["MNEKF"]
    return (worst_from_4s(columns, T2_factor, Tc_factor)[0], estimate["T2"] / (T2_factor * T2N) - 1,
            2 * estimate["T2_std"] / estimate["T2"], float(identification["trusted"]))


def joint_seeds(Q=None) -> None:
    """The third table's brisk drives over :data:`SEEDS` (see the module docstring)."""
    from concurrent.futures import ProcessPoolExecutor

    print(f"| drive | true T2 [T2N] | true Tc / assumed | T2 from 4 s: median / worst of {len(SEEDS)} seeds | "
          "within 2 % from 4 s | median final error of T2 | trusted | trusted, outside their band | "
          "largest final error trusted |")
    print("|---|---|---|---|---|---|---|---|---|")
    drives = [(name, controller, reference) for name, (controller, reference, _) in PROFILES.items()
              if reference != "trapezoid"]
    every = []
    with ProcessPoolExecutor(2) as pool:
        for name, controller, reference in drives:
            for f in WRONG_SHAFT_T2:
                for g in SEED_TC_FACTORS:
                    cases = [(controller, reference, f, g, s, Q) for s in SEEDS]
                    runs = np.array(list(pool.map(joint_seed_run, cases)))
                    every.append(runs)
                    worst, final, band, trusted = runs.T
                    trusted = trusted == 1.0
                    print(f"| {name} | {f:g} | {g:g} | {100 * np.median(worst):.1f} / {100 * worst.max():.1f} % | "
                          f"{int(np.sum(worst <= 0.02))} of {len(runs)} | {100 * np.median(final):+.2f} % | "
                          f"{int(trusted.sum())} | {int(np.sum(trusted & (np.abs(final) > band)))} | "
                          f"{100 * np.abs(final[trusted]).max(initial=0.0):.1f} % |")
    worst, final, band, trusted = np.concatenate(every).T
    trusted = trusted == 1.0
    print(f"\n{int(np.sum(worst <= 0.02))} of {len(worst)} runs within 2 % from 4 s; {int(trusted.sum())} trusted, "
          f"{int(np.sum(trusted & (np.abs(final) > band)))} of them outside their band.")


STEADY_T2, STEADY_SEEDS = (0.7, 1.0, 2.5, 4.0), (5, 6, 7, 8)


def steady_load_run(args) -> tuple[np.ndarray, float, float]:
    """One run of ``--steady-load``: the times of the load steps found after the true one (any
    member), T2's largest error from 4 s and its final error."""
    controller, T2_factor, seed = args
    d, y = drive(T2_factor * T2N, DURATION, NOISE, seed, controller, "steady")
    estimator = MNEKF(FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc")),
                      [x * T2N for x in INITIAL_T2])
    found, T2 = np.zeros(len(y), bool), np.zeros(len(y))
    window = estimator.config.load_steps.window
    for k in range(len(y)):
        T2[k] = estimator.step(d.me[k], y[k]).T2
        found[k] = (estimator.load_step_state()["found"] != 0).any()
    error = T2 / (T2_factor * T2N) - 1
    false = d.time[found & (d.time > 0.5 + window * estimator.config.Ts)]
    return false, float(np.abs(error[d.time >= 4.0]).max()), float(error[-1])


def steady_load() -> None:
    """``--steady-load``: the load-step test where the load steps once (0.5 pu at 0.5 s) and is
    then held, both brisk drives' reversals, identify: [T2, Tc], seeds 5-8: how many load steps
    the filters find that are not there, when, and what T2 ends at."""
    cases = [(c, f, s) for c in ("state", "pi") for f in STEADY_T2 for s in STEADY_SEEDS]
    with ProcessPoolExecutor(2) as pool:
        runs = dict(zip(cases, pool.map(steady_load_run, cases)))
    print(f"A load that steps once at 0.5 s and is then held, speed reversals every 1.5 s from 0.05 s, "
          f"identify: [T2, Tc], {len(STEADY_SEEDS)} noise seeds per row")
    print()
    print("| drive | true T2 [T2N] | runs with a step found that is not there | found within 0.3 s after a reversal | "
          "found from 2 s | T2 from 4 s: worst | final error of T2: worst |")
    print("|---|---|---|---|---|---|---|")
    for controller in ("state", "pi"):
        for f in STEADY_T2:
            rows = [runs[(controller, f, s)] for s in STEADY_SEEDS]
            times = np.concatenate([r[0] for r in rows])
            since = (times - 0.05) % 1.5  # time since the last reversal
            print(f"| {controller} | {f:g} | {sum(len(r[0]) > 0 for r in rows)} of {len(rows)} | "
                  f"{int(np.sum(since <= 0.3))} of {len(times)} | {int(np.sum(times >= 2.0))} | "
                  f"{100 * max(r[1] for r in rows):.1f} % | {100 * max(abs(r[2]) for r in rows):.1f} % |")


GENTLE_T2 = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.5)


def joint_gentle_run(args) -> tuple[float, float]:
    """(final error of T2 over its reported 2 sigma, 1.0 where trusted) of one gentle run."""
    from calibration import judged_online
    from cosim.run.trust import band_std

    controller, T2_factor, Tc_factor, seed, Q = args
    d, y = drive(T2_factor * T2N, DURATION, NOISE, seed, controller, "trapezoid", Tc_factor * TC)
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"), **trial_walk(Q))
    estimator = MNEKF(config, [x * T2N for x in INITIAL_T2])
    online = judged_online(estimator, d.time, d.me, y)
    T2 = online.recorded[-1, online.column["MNEKF.T2"]]
    band = 2 * band_std(estimator.member_T2_std(), list(online.weights.values()))
    return (T2 / (T2_factor * T2N) - 1) * T2 / band, float(not online.verdict.warnings)


def joint_gentle(Q=None) -> None:
    """The shaft identified on the gentle profiles (see the module docstring)."""
    from concurrent.futures import ProcessPoolExecutor

    cases = [(c, f, g, s) for c in ("state", "pi") for f in GENTLE_T2 for g in SEED_TC_FACTORS for s in (5, 6)]
    cases = [(*case, Q) for case in cases]
    with ProcessPoolExecutor(2) as pool:
        ratio, trusted = np.array(list(pool.map(joint_gentle_run, cases))).T
    kept = np.abs(ratio[trusted == 1.0])
    print(f"{len(kept)} of {len(cases)} trusted; among them |final error| / band: median {np.median(kept):.2f}, "
          f"96 % {np.quantile(kept, 0.96):.2f}, largest {kept.max():.2f}; {int(np.sum(kept > 1))} outside their band.")


def band_calibration(runs: int = 96) -> tuple[float, float]:
    """(share of final errors inside 2 sigma, 2 sigma / RMS final error) over seeded runs."""
    rng = np.random.default_rng(2026)
    drives = [(c, r) for c, r, _ in PROFILES.values() if r != "trapezoid"]
    errors, bands = [], []
    for i in range(runs):
        T2 = rng.uniform(0.7, 5.0) * T2N
        controller, reference = drives[i % 2]
        d, y = drive(T2, 6.0, NOISE, 100 + i, controller, reference)
        r = MNEKF(FilterConfig(R=measurement_noise_variance(y)), [x * T2N for x in INITIAL_T2]).run(d.me, y)
        x4 = r.members[-1, :, 4]
        errors.append(r.T2[-1] / T2 - 1)
        bands.append(2 * fused_T2_std(np.sqrt(r.P_diag[-1, :, 4]) / x4**2, r.weights[-1]) / r.T2[-1])
    errors, bands = np.array(errors), np.array(bands)
    return float(np.mean(np.abs(errors) <= bands)), float(np.median(bands) / np.sqrt(np.mean(errors**2)))


def main() -> None:
    print("| true T2 [T2N] | " + " | ".join(f"{f:g}" for f in TRUE_T2) + " |")
    print("|---|" + "---|" * len(TRUE_T2))
    for profile in PROFILES:
        cells = [case(profile, factor) for factor in TRUE_T2]
        print(f"| {profile}: max / final / 2σ | " + " | ".join(
            f"{100 * a:.1f} / {100 * b:+.1f} / {100 * c:.0f} %{' warned' if c > UNCERTAIN else ''}" for a, b, c in cells) + " |")
    print()
    drives = [(name, controller, reference) for name, (controller, reference, _) in PROFILES.items()
              if reference != "trapezoid"]
    print("| true Tc / assumed | " + " | ".join(f"{name}, T2 = {f:g} T2N" for name, _, _ in drives
                                              for f in WRONG_SHAFT_T2) + " |")
    print("|---|" + "---|" * (len(drives) * len(WRONG_SHAFT_T2)))
    for Tc_factor in TC_FACTORS:
        cells = [wrong_shaft(controller, reference, f, Tc_factor) for _, controller, reference in drives
                 for f in WRONG_SHAFT_T2]
        print(f"| {Tc_factor:g} | " + " | ".join(cells) + " |")
    print()
    print("With identify: [T2, Tc]: final error of T2 / of Tc (the largest of each from 4 s), innovation test")
    print()
    print("| true Tc / assumed | " + " | ".join(f"{name}, T2 = {f:g} T2N" for name, _, _ in drives
                                              for f in WRONG_SHAFT_T2) + " |")
    print("|---|" + "---|" * (len(drives) * len(WRONG_SHAFT_T2)))
    for Tc_factor in TC_FACTORS:
        cells = [wrong_shaft(controller, reference, f, Tc_factor, joint=True) for _, controller, reference in drives
                 for f in WRONG_SHAFT_T2]
        print(f"| {Tc_factor:g} | " + " | ".join(cells) + " |")
    print()
    inside, ratio = band_calibration()
    print(f"Where the model fits (96 seeded brisk runs): the 2σ band holds the final error in {100 * inside:.0f} % "
          f"of the runs and is {ratio:.1f}x the RMS final error.")


# the kinds of reasons a run gives for not trusting itself (cosim.run.trust), by a phrase of each
REASONS = {"has not settled": "not settled", "does not fit": "the model does not fit", "disagree": "members disagree",
           "determine": "not determined", "no information": "no information", "stopped": "detection stopped",
           "before the end": "a change before the end", "left out of the fused": "a member left behind",
           "rests on the Tc given": "a wrong shaft not ruled out"}


def bench_cell(case) -> tuple:
    """One bench run (:class:`bench_runs.Case`): the final error of T2, its largest error from 4 s,
    whether the run trusts itself, and the kinds of reason it gives where it does not."""
    run = case.run()
    error = run["T2"] / run["truth"] - 1
    warnings = run["identification"]["warnings"]
    kinds = {kind for w in warnings for phrase, kind in REASONS.items() if phrase in w}
    return float(error[-1]), float(np.abs(error[run["time"] >= 4.0]).max()), not warnings, kinds


def bench_table() -> None:
    """``--bench``: the template's estimator on the bench plant, one effect at a time
    (``tests/bench_runs.py``), through the FMU and the master."""
    from bench_runs import CONTROLLERS, EFFECTS, T2_RANGE, Case

    cases = [Case(effect, size, controller, T2) for effect, sizes in EFFECTS.items() for size in range(len(sizes))
             for controller in CONTROLLERS for T2 in T2_RANGE]
    with ProcessPoolExecutor(2) as pool:
        cells = dict(zip(cases, pool.map(bench_cell, cases)))
    print(f"On the bench plant, one effect at a time, the template's estimator (T2 {', '.join(f'{t:g}' for t in T2_RANGE)} "
          "T2N under each controller): T2 at the end, min ... max; the largest error from 4 s; runs trusted (the "
          "largest final error among them)")
    print()
    print("| effect | size | " + " | ".join(f"{c} controller: T2 at the end / largest from 4 s / trusted"
                                          for c in CONTROLLERS) + " |")
    print("|---|---|" + "---|" * len(CONTROLLERS))
    for effect, sizes in EFFECTS.items():
        for size, (label, _) in enumerate(sizes):
            parts = []
            for controller in CONTROLLERS:
                runs = [cells[Case(effect, size, controller, T2)] for T2 in T2_RANGE]
                finals = [100 * r[0] for r in runs]
                trusted = [abs(100 * r[0]) for r in runs if r[2]]
                parts.append(f"{min(finals):+.1f} … {max(finals):+.1f} % / {100 * max(r[1] for r in runs):.1f} % / "
                             f"{len(trusted)} of {len(runs)}" + (f" ({max(trusted):.1f} %)" if trusted else ""))
            print(f"| {effect} | {label or '-'} | " + " | ".join(parts) + " |")
    counts = {kind: sum(kind in r[3] for r in cells.values()) for kind in REASONS.values()}
    print()
    print("Reasons the runs not trusted give: " + "; ".join(f"{kind} ({n})" for kind, n in counts.items() if n) + ".")


SEARCH_DELAYS, SEARCH_LAGS = (0, 1, 2, 3), (0.0, 0.0007, 0.0015, 0.0024, 0.0042)  # lags none of the candidates
SEARCH = ["estimators[0].filter.delay=auto", "estimators[0].filter.torque_lag=auto"]
SEARCH_ENCODER = "sensors.w1={encoder: {counts_per_rev: 8192, speed_base_rpm: 1500, angle: phi1}, delay: DELAY}"


def search_cell(args) -> tuple:
    """One bench run with ``delay: auto`` and ``torque_lag: auto``: the speed ``delay`` samples
    late (from an encoder where ``encoder``), a current loop of ``Tq``; the delay and the lag
    found, the largest error of T2 from 4 s, whether the run trusts itself."""
    from bench_runs import Case

    delay, Tq, controller, T2, encoder = args
    sensor = SEARCH_ENCODER.replace("DELAY", str(delay)) if encoder else f"sensors.w1={{delay: {delay}}}"
    run = Case("none", 0, controller, T2).run(extra=[sensor, f"plant.parameters.Tq={Tq}", *SEARCH])
    estimate = run["identification"]["T2"]["MNEKF"]
    error = np.abs(run["T2"] / run["truth"] - 1)[run["time"] >= 4.0].max()
    return estimate["delay_samples"], estimate["torque_lag_s"], float(error), not run["identification"]["warnings"]


def search_table() -> None:
    """``--input-search``: ``delay: auto`` and ``torque_lag: auto`` on the bench plant."""
    from bench_runs import CONTROLLERS, T2_RANGE

    rows = [(d, q, False) for d in SEARCH_DELAYS for q in SEARCH_LAGS] + [(1, 0.001, True), (1, 0.003, True)]
    cases = [(d, q, c, T2, e) for d, q, e in rows for c in CONTROLLERS for T2 in T2_RANGE]
    with ProcessPoolExecutor(2) as pool:
        cells = dict(zip(cases, pool.map(search_cell, cases)))
    print(f"On the bench plant, the speed late and a current loop, the estimator told neither (delay: auto, "
          f"torque_lag: auto; T2 {', '.join(f'{t:g}' for t in T2_RANGE)} T2N under each controller, white speed "
          "noise 1e-3 pu; the last two rows with the speed from an 8192-count encoder, which the sensor declares): "
          "the delay found right, the lag found (min ... max), the largest error of T2 from 4 s, the runs trusted")
    print()
    print("| speed | delay | current loop | delay found | lag found | largest error from 4 s | trusted |")
    print("|---|---|---|---|---|---|---|")
    for d, q, e in rows:
        runs = [cells[(d, q, c, T2, e)] for c in CONTROLLERS for T2 in T2_RANGE]
        lags = [1e3 * r[1] for r in runs]
        print(f"| {'encoder' if e else 'sampled'} | {d} | {1e3 * q:g} ms | {sum(r[0] == d for r in runs)} of "
              f"{len(runs)} | {min(lags):.2f} … {max(lags):.2f} ms | {100 * max(r[2] for r in runs):.1f} % | "
              f"{sum(r[3] for r in runs)} of {len(runs)} |")
    wrong = [(c, 1e3 * cells[c][1]) for c in cases if c[1] and abs(cells[c][1] / c[1] - 1) > 0.2]
    print()
    print(f"Lags found more than 20 % off: {len(wrong)} of {sum(1 for c in cases if c[1])}"
          + ("" if not wrong else " (" + "; ".join(f"{1e3 * c[1]:g} ms under the {c[2]} controller at {c[3]:g} T2N: "
                                                   f"{lag:.2f} ms" for c, lag in wrong) + ")") + ".")


MOTOR_T1, MOTOR_TC = (0.85, 1.15), (0.6, 1.6)  # the bench's T1 and Tc as fractions of what the filters assume


def motor_cell(args) -> tuple:
    """One bench run whose motor (T1) and shaft (Tc) are ``T1_factor`` and ``Tc_factor`` of what
    the filters assume, identifying ``identify`` (``load``: the filters' load model): the
    largest errors of T2, T1 and Tc from 6 s (None where not identified), the final errors of
    T2 and T1, T2's band (2σ), whether trusted."""
    from bench_runs import T1, Case

    identify, load, controller, T2, T1_factor, Tc_factor = args
    run = Case("none", 0, controller, T2).run(extra=[f"plant.parameters.T1={T1_factor * T1}",
                                                      f"plant.parameters.Tc={Tc_factor * 0.0026}",
                                                      f"estimators[0].identify=[{', '.join(identify)}]",
                                                      f"estimators[0].filter.load={load}"])
    late = run["time"] >= 6.0
    truth = {"T2": run["truth"][late], "T1": T1_factor * T1, "Tc": Tc_factor * 0.0026}
    errors = [float(np.abs(run[key][late] / truth[key] - 1).max()) if key in run else None
              for key in ("T2", "T1", "Tc")]
    verdict = run["identification"]
    estimate = verdict["T2"]["MNEKF"]
    T1_final = verdict["T1"]["MNEKF"]["error_percent"] / 100 if "T1" in verdict else None
    return (*errors, estimate["error_percent"] / 100, T1_final, 2 * estimate["T2_std"] / estimate["T2"],
            not verdict["warnings"])


# the drives whose profile makes the shaft ring (the docs: T1, T2 and Tc separated, read off the
# --motor table, whose noise is the bench's seed 7), and the other noise seeds they are checked over
RINGING = [("PI", T2) for T2 in (0.5, 1.0, 2.0, 4.0)] + [("state", 4.0)]
MOTOR_SEEDS = range(8, 18)


def motor_seed_cell(args) -> tuple:
    """:func:`motor_cell` of ``identify: [T1, T2, Tc]`` with the noise ``seed``."""
    controller, T2, T1_factor, Tc_factor, seed = args
    from bench_runs import T1, Case

    run = Case("none", 0, controller, T2).run(extra=[f"plant.parameters.T1={T1_factor * T1}",
                                                      f"plant.parameters.Tc={Tc_factor * 0.0026}",
                                                      "estimators[0].identify=[T1, T2, Tc]", f"noise.seed={seed}"])
    late = run["time"] >= 6.0
    truth = {"T2": run["truth"][late], "T1": T1_factor * T1, "Tc": Tc_factor * 0.0026}
    errors = [float(np.abs(run[key][late] / truth[key] - 1).max()) for key in ("T2", "T1", "Tc")]
    return (*errors, not run["identification"]["warnings"])


def motor_seeds() -> None:
    """``--motor-seeds``: the first ``--motor`` table's ringing drives over the noise seeds
    :data:`MOTOR_SEEDS`, identify: [T1, T2, Tc]: how often T1 and T2 stay within 2 % and Tc
    within 3 % from 6 s, and how often a run outside that is trusted."""
    cases = [(c, T2, t1, tc, seed) for c, T2 in RINGING for t1 in MOTOR_T1 for tc in MOTOR_TC for seed in MOTOR_SEEDS]
    with ProcessPoolExecutor(2) as pool:
        cells = dict(zip(cases, pool.map(motor_seed_cell, cases)))
    print(f"On the bench plant, identify: [T1, T2, Tc], the drives whose profile makes the shaft ring, T1 and Tc "
          f"off as in the --motor table, over the noise seeds {MOTOR_SEEDS.start}-{MOTOR_SEEDS.stop - 1}: the "
          "largest errors from 6 s (median / worst over the seeds), the runs within the aim (T1 and T2 within 2 %, "
          "Tc within 3 %), the runs trusted, and the runs trusted outside the aim")
    print()
    print("| controller | T2 | T1 | Tc | T2 from 6 s | T1 from 6 s | Tc from 6 s | within the aim | trusted | "
          "trusted, outside the aim |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    every = []
    for c, T2 in RINGING:
        for t1 in MOTOR_T1:
            for tc in MOTOR_TC:
                runs = np.array([cells[(c, T2, t1, tc, seed)] for seed in MOTOR_SEEDS])
                every.append(runs)
                within = (runs[:, 0] < 0.02) & (runs[:, 1] < 0.02) & (runs[:, 2] < 0.03)
                trusted = runs[:, 3] == 1.0
                spans = " | ".join(f"{100 * np.median(runs[:, j]):.1f} / {100 * runs[:, j].max():.1f} %" for j in range(3))
                print(f"| {c} | {T2:g} T2N | {t1:g}x | {tc:g}x | {spans} | {int(within.sum())} of {len(runs)} | "
                      f"{int(trusted.sum())} | {int(np.sum(trusted & ~within))} |")
    runs = np.concatenate(every)
    within = (runs[:, 0] < 0.02) & (runs[:, 1] < 0.02) & (runs[:, 2] < 0.03)
    trusted = runs[:, 3] == 1.0
    print()
    print(f"{int(within.sum())} of {len(runs)} runs within the aim; {int(trusted.sum())} trusted, "
          f"{int(np.sum(trusted & ~within))} of them outside it (the largest errors of those from 6 s: "
          f"{100 * runs[trusted & ~within, 0].max(initial=0):.1f} % in T2, {100 * runs[trusted & ~within, 1].max(initial=0):.1f} % "
          f"in T1, {100 * runs[trusted & ~within, 2].max(initial=0):.1f} % in Tc).")


def motor_table() -> None:
    """``--motor``: ``identify: [T1, T2, Tc]`` and ``[T1, T2]`` on the bench plant with a motor
    and a shaft the filters were not told, beside ``[T2, Tc]`` and ``[T2]`` on the same runs;
    and ``[T1, T2]`` with the load a random walk (``filter.load: walk``), the default before."""
    from bench_runs import CONTROLLERS, T2_RANGE

    modes = [(("T1", "T2", "Tc"), "auto", ("T2", "Tc"), MOTOR_TC), (("T1", "T2"), "auto", ("T2",), (1.0,)),
             (("T1", "T2"), "walk", ("T2",), (1.0,))]
    cases = {(identify, load, c, T2, t1, tc) for new, load, old, shafts in modes for identify, load in
             ((new, load), (old, "auto")) for c in CONTROLLERS for T2 in T2_RANGE for t1 in MOTOR_T1 for tc in shafts}
    cases = sorted(cases)
    with ProcessPoolExecutor(2) as pool:
        cells = dict(zip(cases, pool.map(motor_cell, cases)))
    percent = lambda v: "—" if v is None else f"{100 * v:.1f} %"  # noqa: E731
    for new, load, old, shafts in modes:
        print(f"On the bench plant, the template's estimator with identify: [{', '.join(new)}], filter.load: {load} "
              f"(and, for comparison, [{', '.join(old)}], which takes T1 as given) on drives whose T1 is "
              f"{' or '.join(f'{t:g}' for t in MOTOR_T1)}x and Tc {' or '.join(f'{t:g}' for t in shafts)}x what the "
              "filters assume, white speed noise 1e-3 pu, 8 s: the largest errors from 6 s, the final errors of T2 "
              "(against its band, 2σ) and of T1, and the verdict")
        print()
        print(f"| controller | T2 | T1 | Tc | [{', '.join(old)}]: T2 from 6 s / trusted | T2 from 6 s | T1 from 6 s | "
              "Tc from 6 s | T2 at the end / band | T1 at the end | trusted |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        runs = []
        for c in CONTROLLERS:
            for T2 in T2_RANGE:
                for t1 in MOTOR_T1:
                    for tc in shafts:
                        a, b = cells[(old, "auto", c, T2, t1, tc)], cells[(new, load, c, T2, t1, tc)]
                        runs.append(b)
                        print(f"| {c} | {T2:g} T2N | {t1:g}x | {tc:g}x | {percent(a[0])} / {'yes' if a[6] else 'no'} | "
                              f"{percent(b[0])} | {percent(b[1])} | {percent(b[2])} | {100 * b[3]:+.1f} % / "
                              f"± {100 * b[5]:.1f} % | {100 * b[4]:+.1f} % | {'yes' if b[6] else 'no'} |")
        trusted = [r for r in runs if r[6]]
        within = sum(r[0] < 0.02 and r[1] < 0.02 and (r[2] is None or r[2] < 0.03) for r in trusted)
        print()
        print(f"[{', '.join(new)}], load {load}: {len(trusted)} of {len(runs)} runs trusted; of those, T2 and T1 within "
              f"2 %{' and Tc within 3 %' if 'Tc' in new else ''} from 6 s: {within}; trusted with T2's final error "
              f"outside its band: {sum(abs(r[3]) > r[5] for r in trusted)}; trusted more than 5 % off at the end: "
              f"{sum(abs(r[3]) > 0.05 for r in trusted)} in T2, {sum(abs(r[4]) > 0.05 for r in trusted)} in T1 (the "
              f"largest {100 * max(abs(r[4]) for r in trusted):.1f} %).")
        print()


# the walks of 1/T2 compared: constant at 1e-6 (the default before the band calibration), at 1e-7
# (Q's default), and the opening (estimators.opening) held for these seconds, then narrowed over as long
OPENING_SECONDS = (0.5, 1.0, 2.0, 3.0)
OPENING_T2 = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
OPENING_TC = (0.6, 1.0, 1.6)


def walks(joint: bool) -> dict[str, list[str]]:
    """The settings of the walk compared (the template's ``--set``), by label."""
    out = {"constant 1e-6": Q_setting(walk_of_inv_T2(1e-6, joint)), "constant 1e-7": [CONSTANT_WALK]}
    out.update({f"opening {t:g} + {t:g} s": [f"estimators[0].filter.walk={{seconds: {t:g}}}"] for t in OPENING_SECONDS})
    return out


def opening_bench_cell(args) -> tuple:
    """One bench run of ``--opening-search``: the largest errors of T2 from 0.7 s (0.5 s after the
    first transient) and from 2 s, of Tc from 2 s, the final error and 2 sigma of T2, trusted."""
    from bench_runs import Case

    controller, T2, Tc, change = args
    run = Case("none", 0, controller, T2).run([JOINT, f"plant.parameters.Tc={Tc * TC}", *change])
    error, time = run["T2"] / run["truth"] - 1, run["time"]
    Tc_error = run["Tc"] / (Tc * TC) - 1
    estimate = run["identification"]["T2"]["MNEKF"]
    return (float(np.abs(error[time >= 0.7]).max()), float(np.abs(error[time >= 2.0]).max()),
            float(np.abs(Tc_error[time >= 2.0]).max()), float(error[-1]), 2 * estimate["T2_std"] / estimate["T2"],
            not run["identification"]["warnings"])


def opening_table(cells: dict, settings: dict, runs: list, joint: bool = True, reference: str = "constant 1e-6") -> None:
    """The rows of ``--opening-search`` and ``--opening-check``: per setting of the walk, over the
    runs, the largest errors, the runs whose largest error from the first transient exceeds the
    reference's by more than 0.1 point, the bands and the runs trusted (Tc's errors ``joint``)."""
    print("| walk of 1/T2 | T2 from the first transient: worst / median | worse than with 1e-6 (by > 0.1 "
          "point) | T2 from 2 s: worst / median | Tc from 2 s: worst / median | final error of T2: RMS | 2σ of T2 at "
          "the end: median | runs trusted |")
    print("|---|---|---|---|---|---|---|---|")
    for label in settings:
        rows = np.array([cells[(*run, label)] for run in runs])
        base = np.array([cells[(*run, reference)] for run in runs])
        worse = int(np.sum(np.round(100 * rows[:, 0], 1) > np.round(100 * base[:, 0], 1) + 0.1 + 1e-9))
        shaft = f"{100 * rows[:, 2].max():.1f} / {100 * np.median(rows[:, 2]):.1f} %" if joint else "—"
        print(f"| {label} | {100 * rows[:, 0].max():.1f} / {100 * np.median(rows[:, 0]):.1f} % | "
              f"{'—' if label == reference else worse} | {100 * rows[:, 1].max():.1f} / {100 * np.median(rows[:, 1]):.1f} % "
              f"| {shaft} | {100 * np.sqrt(np.mean(rows[:, 3] ** 2)):.2f} % | {100 * np.median(rows[:, 4]):.2f} % | "
              f"{int(rows[:, 5].sum())} of {len(rows)} |")


def opening_search() -> None:
    """``--opening-search``: the walk's opening over several durations, identifying T2 and Tc, on
    the runs its duration was chosen on: the bench plant, and the independent simulator's
    recordings of the first and third tables' drives with the noise seeds :data:`SEARCH_SEEDS`."""
    from bench_runs import CONTROLLERS

    settings = walks(joint=True)
    runs = [(c, T2, Tc) for c in CONTROLLERS for T2 in OPENING_T2 for Tc in OPENING_TC]
    cases = [(*run, label) for run in runs for label in settings]
    with ProcessPoolExecutor(2) as pool:
        cells = dict(zip(cases, pool.map(opening_bench_cell, [(*run, settings[label]) for *run, label in cases])))
    print(f"On the bench plant, identify: [T2, Tc], {len(runs)} runs (both controllers, T2 "
          f"{', '.join(f'{t:g}' for t in OPENING_T2)} T2N, Tc {', '.join(f'{t:g}' for t in OPENING_TC)}x the "
          "assumed, 8 s, white speed noise 1e-3 pu), each with the walks below:")
    print()
    opening_table(cells, settings, runs)
    print()
    synthetic_opening_table(True, settings, SEARCH_SEEDS)


def opening_check_cell(args) -> tuple:
    """One synthetic recording of ``--opening-check`` replayed with the template (noise ``seed``):
    as :func:`opening_bench_cell`, from 0.5 s after the profile's first transient."""
    profile, T2_factor, Tc_factor, seed, joint, change = args
    controller, reference, first = PROFILES[profile]
    columns, identification = template_run(controller, reference, T2_factor, Tc_factor,
                                           [JOINT] * joint + list(change), seed)
    time, error = columns["time"], columns["MNEKF.T2"] / (T2_factor * T2N) - 1
    Tc_error = columns["MNEKF.Tc"] / (Tc_factor * TC) - 1 if joint else np.zeros_like(error)
    estimate = identification["T2"]["MNEKF"]
    return (float(np.abs(error[time >= first + 0.5]).max()), float(np.abs(error[time >= 2.0]).max()),
            float(np.abs(Tc_error[time >= 2.0]).max()), float(error[-1]), 2 * estimate["T2_std"] / estimate["T2"],
            not identification["warnings"])


SEARCH_SEEDS, CHECK_SEEDS = (5, 6, 7, 8), (9, 10, 11, 12)


def synthetic_opening_table(joint: bool, settings: dict, seeds) -> None:
    """:func:`opening_table` over the independent simulator's recordings of the four profiles with
    the noise ``seeds``: identifying T2 and Tc (``joint``; true T2 1, 2.5, 4 T2N, Tc 0.6, 1, 1.6x) or
    T2 alone (the first table's T2, the filters' shaft)."""
    runs = ([(p, f, g, s) for p in PROFILES for f in WRONG_SHAFT_T2 for g in SEED_TC_FACTORS for s in seeds] if joint
            else [(p, f, 1.0, s) for p in PROFILES for f in TRUE_T2 for s in seeds])
    cases = [(*run, label) for run in runs for label in settings]
    with ProcessPoolExecutor(2) as pool:
        cells = dict(zip(cases, pool.map(opening_check_cell, [(*run, joint, settings[label]) for *run, label in cases])))
    print(f"identify: [{'T2, Tc' if joint else 'T2'}]: {len(runs)} recordings of the independent simulator (the four "
          f"profiles, noise seeds {', '.join(map(str, seeds))}), replayed with the template and the walks below:")
    print()
    opening_table(cells, settings, runs, joint)
    print()


def opening_check() -> None:
    """``--opening-check``: the default walk against 1/T2's walk at 1e-6 on recordings it was not
    chosen on (the independent simulator's, the noise seeds :data:`CHECK_SEEDS`), cell for cell:
    identifying T2 and Tc, and T2 alone (where ``walk: auto`` keeps Q's walk)."""
    joint = {k: v for k, v in walks(joint=True).items() if k in ("constant 1e-6", "constant 1e-7")}
    joint["the default (opening 2 + 2 s)"] = []
    synthetic_opening_table(True, joint, CHECK_SEEDS)
    synthetic_opening_table(False, {"constant 1e-6": walks(joint=False)["constant 1e-6"],
                                    "the default (constant 1e-7)": []}, CHECK_SEEDS)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group()
    for flag in ("--joint-search", "--joint-seeds", "--joint-gentle", "--bench", "--steady-load", "--input-search",
                 "--motor", "--motor-seeds", "--opening-search", "--opening-check"):
        mode.add_argument(flag, action="store_true")
    parser.add_argument("--walk-inv-T2", type=float, default=None,
                        help="with --joint-seeds or --joint-gentle: the joint filters' random walk of 1/T2 (Q, per "
                             "sample) instead of the default")
    args = parser.parse_args()
    if args.walk_inv_T2 is not None and not (args.joint_seeds or args.joint_gentle):
        parser.error("--walk-inv-T2 goes with --joint-seeds or --joint-gentle")
    from published import recorded

    with recorded(__file__):
        if args.joint_search:
            joint_search()
        elif args.joint_seeds:
            joint_seeds(walk_of_inv_T2(args.walk_inv_T2, joint=True))
        elif args.joint_gentle:
            joint_gentle(walk_of_inv_T2(args.walk_inv_T2, joint=True))
        elif args.bench:
            bench_table()
        elif args.steady_load:
            steady_load()
        elif args.input_search:
            search_table()
        elif args.motor:
            motor_table()
        elif args.motor_seeds:
            motor_seeds()
        elif args.opening_search:
            opening_search()
        elif args.opening_check:
            opening_check()
        else:
            main()
