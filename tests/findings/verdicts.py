"""The verdict as a classifier: how often a run trusts a wrong T2 and refuses a right one.

    python tests/findings/verdicts.py [--runs N]    # N null and N misfit recordings (400 each: about 20 min)
    python tests/findings/verdicts.py --cut 1       # the null set's verdicts without the logs' last second

Recordings of the independent simulator (``tests/synthetic.py``: scipy RK45, the torque held
over each sample), 8 s each, true T2 drawn from 0.7-5 T2N, the project's state controller and a
PI on the measured speed alternating, speed noise 5e-4, 1e-3 or 2e-3 pu, on six profiles:

- brisk: ``reversals`` (+-1 pu every 1.5 s, the load alternating 0.6 / 0.2 pu every 2 s),
  ``staircase`` (speed steps of different sizes every 1.2 s, a load switched on and off),
  ``frequent`` (the reversals, the load stepping every 1.1 s);
- gentle: ``trapezoid`` (ramps with dwells, the load switched at constant speed),
  ``irregular`` (the trapezoid, load steps of irregular size at irregular times), ``ramp`` (the
  trapezoid under a load growing slowly from 1 to 7 s).

The null set: the filters' model is the drive's. The misfit set, one effect a run: the shaft's
Tc 0.70-0.75x or 1.25-1.30x the filters'; the filters told a T1 0.85-0.95x or 1.05-1.15x the
motor's; the logged torque 5 % above or below the one applied (a torque constant off); an
unannounced change of the load's T2 by x0.5-x2 at 3-7 s. Each recording is replayed in three
modes with the template's MNEKF (started at 6.5, 2 and 0.5 T2N, the default settings, R read
off the measurement; identifying T2 alone, with the shaft check's copies on a Tc 25 % lower and
higher), stepped online and judged at the end as ``cosim run`` judges it
(``cosim.run.trust``): T2 alone without change detection (``changes: off``), T2 alone as the
template ships (``changes: detect``), and T2 with Tc (``identify: [T2, Tc]``, ``changes:
detect``). Identifying the shaft, a wrong Tc is no misfit: those runs count as null there.

Each run is judged against the true T2 at its end (after a change, the new one): within its band (the final error inside the
2σ the run reports) or outside it, and confidently wrong (trusted, outside the band and more
than 5 % off). Per mode, set and kind of profile: trusted within the band, refused though
within the band, trusted outside the band, confidently wrong, and of the misfits that leave T2
more than 5 % off, how many are refused. Runs of odd index are the held-out half (no threshold
of the checks was chosen on them, nor on the even half: the checks' constants come from the
other findings' seeds, ``cosim.run.trust``); the even half is reported beside it, so that a
later choice made on it can be reported on the odd one. The second table: the issue's
figures on the held-out half (trusted outside the band over the null and misfit sets
together); the third: the held-out misfits by kind, where the wrong answers come from.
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

from calibration import INITIAL_T2, judged_online  # noqa: E402
from estimators import MNEKF, ChangeDetection, FilterConfig, ShaftCheck, measurement_noise_variance  # noqa: E402
from synthetic import T1, T2N, TC, drive  # noqa: E402

SEED = 31_000  # not a seed of the other findings or tests
DURATION = 8.0  # s
NOISES = (5e-4, 1e-3, 2e-3)  # pu
BRISK, GENTLE = ("reversals", "staircase", "frequent"), ("trapezoid", "irregular", "ramp")
MISFITS = ("Tc", "T1", "gain", "change")
CONFIDENTLY_WRONG = 0.05  # |final error| beyond which a trusted run outside its band is confidently wrong


@dataclass(frozen=True)
class Mode:
    """How a recording is replayed: T2 alone or with Tc, change detection on or off."""

    name: str
    identify: tuple[str, ...]
    detect: bool

    def estimator(self, measured: np.ndarray, T1_told: float):
        """The template's MNEKF as ``cosim run`` builds it: identifying T2 alone, with the
        shaft check (copies on a Tc 25 % lower and higher, :class:`estimators.ShaftCheck`)."""
        R = measurement_noise_variance(measured)

        def on_shaft(Tc: float):
            config = FilterConfig(R=R, identify=self.identify, T1=T1_told, Tc=Tc)
            return MNEKF(config, [f * T2N for f in INITIAL_T2], changes=ChangeDetection() if self.detect else None)

        return on_shaft(TC) if "Tc" in self.identify else ShaftCheck(on_shaft, TC)


MODES = (Mode("T2, changes: off", ("T2",), False), Mode("T2 (the template)", ("T2",), True),
         Mode("T2, Tc", ("T2", "Tc"), True))


@dataclass(frozen=True)
class Case:
    """One recording: the drive, the truth, and what of it the filters are not told."""

    index: int
    seed: int
    misfit: str | None  # one of MISFITS, or None: the null set
    T2: float  # s, before any change
    controller: str
    profile: str
    noise: float
    Tc: float = TC  # the shaft's, s
    T1_told: float = T1  # the filters', s
    gain: float = 1.0  # logged torque / applied torque
    change: tuple[float, float] | None = None  # (time s, T2 after s)

    @property
    def final_T2(self) -> float:
        return self.T2 if self.change is None else self.change[1]

    @property
    def gentle(self) -> bool:
        return self.profile in GENTLE


def drawn(index: int, misfit: bool, seed: int = SEED) -> Case:
    """Case ``index`` of the null set or, ``misfit``, of the misfit set (each depends on its
    index, set and ``seed`` alone; the test draws from another seed)."""
    rng = np.random.default_rng([seed, int(misfit), index])
    base = dict(index=index, seed=seed, T2=float(rng.uniform(0.7, 5.0)) * T2N, controller=("state", "pi")[index % 2],
                profile=(BRISK + GENTLE)[(index // 2) % 6], noise=float(rng.choice(NOISES)))
    if not misfit:
        return Case(misfit=None, **base)
    kind = MISFITS[(index // 12) % len(MISFITS)]
    side = rng.choice((-1.0, 1.0))
    if kind == "Tc":
        return Case(misfit=kind, Tc=TC * (1 + side * rng.uniform(0.25, 0.30)), **base)
    if kind == "T1":
        return Case(misfit=kind, T1_told=T1 * (1 + side * rng.uniform(0.05, 0.15)), **base)
    if kind == "gain":
        return Case(misfit=kind, gain=1 + side * 0.05, **base)
    after = float(np.clip(base["T2"] * np.exp(rng.uniform(np.log(0.5), np.log(2.0))), 0.5 * T2N, 6.5 * T2N))
    return Case(misfit=kind, change=(float(rng.uniform(3.0, 7.0)), after), **base)


def recording(case: Case) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The case's log: time, the torque as logged (``gain`` times the applied) and the measured speed."""
    data, measured = drive(case.T2, DURATION, case.noise, case.seed + case.index, case.controller, case.profile,
                           case.Tc, case.change)
    return data.time, case.gain * data.me, measured


def judged(case: Case) -> list[tuple]:
    """Per mode: (misfit in this mode, trusted, final relative error, relative 2σ band)."""
    time, logged, measured = recording(case)
    rows = []
    for mode in MODES:
        estimator = mode.estimator(measured, case.T1_told)
        online = judged_online(estimator, time, logged, measured)
        estimate = online.verdict.estimates.get(estimator.name)
        if estimate is None or estimate["T2_std"] is None:
            error, band = np.inf, 0.0
        else:
            error, band = estimate["T2"] / case.final_T2 - 1, 2 * estimate["T2_std"] / estimate["T2"]
        misfit = case.misfit is not None and not (case.misfit == "Tc" and "Tc" in mode.identify)
        rows.append((misfit, not online.verdict.warnings, float(error), float(band)))
    return rows


def judged_cut(case: Case, cut: float) -> list[tuple[bool, bool]]:
    """Per mode: whether the run is trusted over the whole recording, and over the same
    recording without its last ``cut`` seconds (a fresh estimator, R read off the shorter log,
    as a user who had stopped the logger earlier)."""
    time, logged, measured = recording(case)
    kept = len(measured) - round(cut / (time[1] - time[0]))
    rows = []
    for mode in MODES:
        whole = judged_online(mode.estimator(measured, case.T1_told), time, logged, measured)
        shorter = judged_online(mode.estimator(measured[:kept], case.T1_told), time[:kept], logged[:kept],
                                measured[:kept])
        rows.append((not whole.verdict.warnings, not shorter.verdict.warnings))
    return rows


def cut_table(runs: int, cut: float) -> None:
    """``--cut``: on the null set, whether a trusted run stays trusted without its last ``cut``
    seconds (the issue asks 95 %), per mode and kind of profile, both halves together (no
    threshold is chosen here)."""
    cases = [drawn(i, False) for i in range(runs)]
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(judged_cut, cases, [cut] * len(cases), chunksize=4))
    print(f"| mode | profiles | null runs | trusted at {DURATION:g} s | of those, trusted without the last {cut:g} s | "
          f"trusted only without the last {cut:g} s |")
    print("|---|---|---|---|---|---|")
    for m, mode in enumerate(MODES):
        for gentle in (False, True):
            rows = [r[m] for c, r in zip(cases, results) if c.gentle == gentle]
            whole = np.array([r[0] for r in rows])
            shorter = np.array([r[1] for r in rows])
            kept = (whole & shorter).sum()
            print(f"| {mode.name} | {'gentle' if gentle else 'brisk'} | {len(rows)} | {whole.sum()} | {kept} "
                  f"({100 * kept / max(whole.sum(), 1):.1f} %) | {(shorter & ~whole).sum()} |")


def table(cases: list[Case], results: list[list[tuple]]) -> None:
    print("| mode | set | profiles | half | runs | trusted, within band | refused, within band | "
          "trusted, outside band | confidently wrong | misfits > 5 % off: refused |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for m, mode in enumerate(MODES):
        for misfit in (False, True):
            for gentle in (False, True):
                for half, parity in (("held out", 1), ("calibration", 0)):
                    rows = [r[m] for c, r in zip(cases, results)
                            if r[m][0] == misfit and c.gentle == gentle and c.index % 2 == parity]
                    if not rows:
                        continue
                    trusted = np.array([r[1] for r in rows])
                    error = np.abs([r[2] for r in rows])
                    inside = error <= np.array([r[3] for r in rows])
                    wrong = trusted & ~inside & (error > CONFIDENTLY_WRONG)
                    off = error > CONFIDENTLY_WRONG
                    refused_off = f"{(off & ~trusted).sum()} of {off.sum()}" if misfit else ""
                    print(f"| {mode.name} | {'misfit' if misfit else 'null'} | {'gentle' if gentle else 'brisk'} | "
                          f"{half} | {len(rows)} | {(trusted & inside).sum()} | {(~trusted & inside).sum()} | "
                          f"{(trusted & ~inside).sum()} | {wrong.sum()} | {refused_off} |")


def summary(cases: list[Case], results: list[list[tuple]]) -> None:
    """The acceptance's figures on the held-out half."""
    print()
    print("| mode | held-out null trusted | trusted outside band (null and misfit) | confidently wrong | "
          "misfits > 5 % off refused |")
    print("|---|---|---|---|---|")
    for m, mode in enumerate(MODES):
        rows = [r[m] for c, r in zip(cases, results) if c.index % 2 == 1]
        null = [r for r in rows if not r[0]]
        trusted = np.array([r[1] for r in rows])
        error = np.abs([r[2] for r in rows])
        outside = error > np.array([r[3] for r in rows])
        misfit = np.array([r[0] for r in rows])
        off = misfit & (error > CONFIDENTLY_WRONG)
        null_trusted = sum(r[1] for r in null)
        print(f"| {mode.name} | {null_trusted} of {len(null)} ({100 * null_trusted / max(len(null), 1):.1f} %) | "
              f"{(trusted & outside).sum()} of {trusted.sum()} ({100 * (trusted & outside).sum() / max(trusted.sum(), 1):.1f} %) | "
              f"{(trusted & outside & (error > CONFIDENTLY_WRONG)).sum()} | {(off & ~trusted).sum()} of {off.sum()} |")


def by_misfit(cases: list[Case], results: list[list[tuple]]) -> None:
    """Where the wrong answers come from: the held-out misfits by kind and mode."""
    print()
    print("| misfit | mode | held-out runs | more than 5 % off | of those refused | trusted outside band | "
          "confidently wrong (brisk / gentle) |")
    print("|---|---|---|---|---|---|---|")
    for kind in MISFITS:
        for m, mode in enumerate(MODES):
            picked = [(c, r[m]) for c, r in zip(cases, results) if c.misfit == kind and c.index % 2 == 1 and r[m][0]]
            if not picked:
                continue
            trusted = np.array([r[1] for _, r in picked])
            error = np.abs([r[2] for _, r in picked])
            outside = error > np.array([r[3] for _, r in picked])
            gentle = np.array([c.gentle for c, _ in picked])
            off = error > CONFIDENTLY_WRONG
            wrong = trusted & outside & off
            print(f"| {kind} | {mode.name} | {len(picked)} | {off.sum()} | {(off & ~trusted).sum()} | "
                  f"{(trusted & outside).sum()} | {(wrong & ~gentle).sum()} / {(wrong & gentle).sum()} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=400, help="recordings in each of the null and misfit sets")
    parser.add_argument("--cut", type=float, default=None, metavar="SECONDS",
                        help="instead: whether the null set's verdicts stay when the logs' last SECONDS are left out")
    args = parser.parse_args()
    if args.cut:
        return cut_table(args.runs, args.cut)
    cases = [drawn(i, misfit) for misfit in (False, True) for i in range(args.runs)]
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(judged, cases, chunksize=4))
    table(cases, results)
    summary(cases, results)
    by_misfit(cases, results)


if __name__ == "__main__":
    from published import recorded

    with recorded(__file__):
        main()
