"""How well the reported ± band holds the final error: the calibration study.

    python tests/findings/band_calibration.py [--runs N]     # about 4 min for N = 600 on two cores
    python tests/findings/band_calibration.py --T2-only --walk-inv-T2 1e-8 --load steps   # a trial
    python tests/findings/band_calibration.py --cut 1        # the verdict without the log's last second

Seeded runs of ``tests/calibration.py`` (the independent simulator, true T2 0.7-5 T2N and,
identifying the shaft, true Tc 0.6-1.6x the assumed; both brisk drives; 6 s; the
template's MNEKF), once identifying T2 alone and once T2 and Tc. For each: the share of the
trusted runs whose final error lies inside the reported 2σ, the band's median against the
RMS final error, the share of runs the check trusts, and the factor by which the band would
have to be scaled to hold 96 % of the trusted runs (below 1: it could be narrower; 96 %
rather than 94 %, the middle of 90-98 %, because the share of 200 fresh runs scatters by
about ±3 % around the true coverage).
Seeds 5000 on: the test (``tests/test_band_calibration.py``) draws its runs from other seeds.

The second table: the same runs by drive and true T2. A share over the whole set can hide a
kind of drive whose band is too narrow; this says which (the mean final error shows a bias
that the band, the filters' own covariance, does not know of), with the factor each group
would need to hold 96 %, and the last line what the worst group's factor would do to the set.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from calibration import DRIVES, coverage, study, walk_of_inv_T2  # noqa: E402

SEED = 5000
T2_RANGES = ((0.7, 1.5), (1.5, 3.0), (3.0, 5.0))  # true T2 in T2N


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=600)
    only = parser.add_mutually_exclusive_group()
    only.add_argument("--joint-only", action="store_true", help="only the runs that identify T2 and Tc")
    only.add_argument("--T2-only", action="store_true", help="only the runs that identify T2 alone")
    parser.add_argument("--walk-inv-T2", type=float, default=None,
                        help="the filters' random walk of 1/T2 (Q, per sample) instead of the default")
    parser.add_argument("--load", choices=("auto", "steps", "walk"), default="auto",
                        help="the load's model (the scenario key filter.load) instead of the default")
    parser.add_argument("--cut", type=float, default=None, metavar="SECONDS",
                        help="instead: whether the verdict stays when the log's last SECONDS are left out")
    args = parser.parse_args()
    if args.cut:
        return cut_table(args)
    print("| identified | parameter | runs trusted | band holds (trusted runs) | median 2σ / RMS error | "
          "factor for 96 % |")
    print("|---|---|---|---|---|---|")
    studies = {joint: study(args.runs, SEED, joint, Q=walk_of_inv_T2(args.walk_inv_T2, joint), load=args.load)
               for joint in ((True,) if args.joint_only else (False,) if args.T2_only else (False, True))}
    for joint, rows in studies.items():
        trusted = rows[:, 4] == 1.0
        for parameter, (e, s) in (("T2", (0, 1)), ("Tc", (2, 3))):
            if parameter == "Tc" and not joint:
                continue
            errors, std = rows[trusted, e], rows[trusted, s]
            needed = float(np.quantile(np.abs(errors) / (2 * std), 0.96))
            ratio = float(np.median(2 * std) / np.sqrt(np.mean(errors ** 2)))
            print(f"| {'T2, Tc' if joint else 'T2'} | {parameter} | {trusted.sum()} of {len(rows)} | "
                  f"{100 * coverage(errors, std):.1f} % | {ratio:.1f} | {needed:.2f} |")
    print()
    print("| identified | drive | true T2 [T2N] | runs trusted | T2: band holds, mean error, factor for 96 % | "
          "Tc: the same |")
    print("|---|---|---|---|---|---|")
    worst = {}  # per study: the largest factor on T2's band a group needs
    for joint, rows in studies.items():
        for d, (controller, profile) in enumerate(DRIVES):
            for lo, hi in T2_RANGES:
                group = (rows[:, 6] == d) & (rows[:, 5] >= lo) & (rows[:, 5] < hi)
                kept = rows[group & (rows[:, 4] == 1.0)]
                cells = []
                for e, s in ((0, 1), (2, 3)) if joint else ((0, 1),):
                    needed = float(np.quantile(np.abs(kept[:, e]) / (2 * kept[:, s]), 0.96))
                    if e == 0:
                        worst[joint] = max(worst.get(joint, 0.0), needed)
                    cells.append(f"{100 * coverage(kept[:, e], kept[:, s]):.0f} %, {100 * np.mean(kept[:, e]):+.2f} %, "
                                 f"{needed:.2f}")
                print(f"| {'T2, Tc' if joint else 'T2'} | {controller}, {profile} | {lo:g}-{hi:g} | "
                      f"{len(kept)} of {group.sum()} | " + " | ".join(cells + [""] * (2 - len(cells))) + " |")
    if True in studies:
        trusted = studies[True][studies[True][:, 4] == 1.0]
        print()
        print(f"Identifying T2 and Tc, the band of T2 scaled by the {worst[True]:.2f} its worst group needs holds "
              f"{100 * coverage(trusted[:, 0], worst[True] * trusted[:, 1]):.1f} % of the trusted runs.")


def cut_table(args) -> None:
    """``--cut``: the verdict of each run against that of the same recording with its last
    ``--cut`` seconds left out (a fresh estimator over the shorter log). A settled, fitting run
    should stay trusted; the issue asks that 95 % do."""
    print(f"| identified | runs | trusted at 6 s | of those, trusted without the last {args.cut:g} s | "
          f"trusted only without the last {args.cut:g} s |")
    print("|---|---|---|---|---|")
    for joint in ((True,) if args.joint_only else (False,) if args.T2_only else (False, True)):
        rows = study(args.runs, SEED, joint, Q=walk_of_inv_T2(args.walk_inv_T2, joint), load=args.load, cut=args.cut)
        whole, shorter = rows[:, 4] == 1.0, rows[:, 7] == 1.0
        kept = (whole & shorter).sum()
        print(f"| {'T2, Tc' if joint else 'T2'} | {len(rows)} | {whole.sum()} | {kept} "
              f"({100 * kept / max(whole.sum(), 1):.1f} %) | {(shorter & ~whole).sum()} |")


if __name__ == "__main__":
    from published import recorded

    with recorded(__file__):
        main()
