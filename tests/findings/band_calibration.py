"""How well the reported ± band holds the final error: the calibration study.

    python tests/findings/band_calibration.py [--runs N]     # about 12 min for N = 600 on two cores

Seeded runs of ``tests/calibration.py`` (the independent simulator, true T2 0.7-5 T2N and,
identifying the shaft, true Tc 0.6-1.6x the assumed; both brisk drives; 6 s; the
template's MNEKF), once identifying T2 alone and once T2 and Tc. For each: the share of the
trusted runs whose final error lies inside the reported 2σ (with and without
``cosim.run.trust.BAND_WIDENING``), the band's median against the RMS final error, the
share of runs the check does not trust, and the factors the band would need to hold 96 %
of the trusted runs (``BAND_WIDENING`` is set from them: 96 % rather than 94 %, the middle
of the 90-98 % the test accepts, because the share of 200 fresh runs scatters by about
±3 % around the true coverage, and a band is better a little wide than a little narrow).
Seeds 5000 on: the test (``tests/test_band_calibration.py``) draws its runs from other seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from calibration import coverage, study  # noqa: E402
from cosim.run.trust import BAND_WIDENING  # noqa: E402

SEED = 5000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=600)
    parser.add_argument("--joint-only", action="store_true", help="only the runs that identify T2 and Tc")
    args = parser.parse_args()
    print("| identified | parameter | runs trusted | band holds (trusted runs) | band without widening | "
          "median 2σ / RMS error | widening for 96 % |")
    print("|---|---|---|---|---|---|---|")
    for joint in (True,) if args.joint_only else (False, True):
        rows = study(args.runs, SEED, joint)
        trusted = rows[:, 4] == 1.0
        for parameter, (e, s) in (("T2", (0, 1)), ("Tc", (2, 3))):
            if parameter == "Tc" and not joint:
                continue
            errors, std = rows[trusted, e], rows[trusted, s]
            widening = BAND_WIDENING[parameter] if joint else 1.0
            raw = std / widening
            needed = float(np.quantile(np.abs(errors) / (2 * raw), 0.96))
            ratio = float(np.median(2 * std) / np.sqrt(np.mean(errors ** 2)))
            print(f"| {'T2, Tc' if joint else 'T2'} | {parameter} | {trusted.sum()} of {len(rows)} | "
                  f"{100 * coverage(errors, std):.1f} % | {100 * coverage(errors, raw):.1f} % | {ratio:.1f} | "
                  f"{needed:.2f} |")


if __name__ == "__main__":
    main()
