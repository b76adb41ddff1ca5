"""How well the default filter settings identify T2 on recordings nobody tuned them for.

    python tests/findings/identification.py      # prints the README's table (about 20 s)

Three bench-like profiles from the independent simulator ``tests/synthetic.py`` (scipy RK45
at rtol 1e-10, the torque held over each sample), speed noise 1e-3 pu, 8 s each, replayed
with the template's estimator (``scenarios/identify_recording.yaml``: an MNEKF started at
6.5, 2 and 0.5 T2N, the default settings of ``estimators.FilterConfig``, R read off the
measurement by ``estimators.measurement_noise_variance``):

- ``reversals``: the project's state controller, step reversals +/-1 pu every 1.5 s, load
  0.6 / 0.2 pu alternating every 2 s from 0.5 s;
- ``trapezoid``: the same controller, one ramp to 0.8 pu, a ramp to -0.5 pu at 3 s and back
  at 5.5 s, a load switched on (0.7 pu) at 1 s, off at 2.5 s, on (0.4 pu) at 4.5 s, each at
  constant speed;
- ``PI on w1``: a PI speed controller on the measured motor speed (the noise inside the
  loop), the trapezoid reference and load.

Each cell: the largest |T2 / T2_true - 1| from 0.5 s after the first speed transient to the
end, and the final error. A finding, not a test: tests/test_identification.py asserts what
must hold.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimators import MNEKF, FilterConfig, measurement_noise_variance  # noqa: E402
from synthetic import T2N, simulate, simulate_pi  # noqa: E402

TRUE_T2 = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.5)
INITIAL_T2 = (6.5, 2.0, 0.5)
NOISE, DURATION = 1e-3, 8.0
PROFILES = {  # name -> (data for a true T2, the first speed transient in s)
    "reversals": (lambda T2: _measured(simulate(T2, DURATION)), 0.05),
    "trapezoid": (lambda T2: _measured(simulate(T2, DURATION, profile="trapezoid")), 0.2),
    "PI on w1": (lambda T2: simulate_pi(T2, DURATION, NOISE), 0.2),
}


def _measured(d):
    return d, d.measured_w1(NOISE, 7)


def case(profile: str, factor: float) -> tuple[float, float]:
    make, first = PROFILES[profile]
    d, y = make(factor * T2N)
    config = FilterConfig(R=measurement_noise_variance(y))
    T2 = MNEKF(config, [x * T2N for x in INITIAL_T2]).run(d.me, y).T2
    error = T2 / (factor * T2N) - 1
    return float(np.abs(error[d.time >= first + 0.5]).max()), float(error[-1])


def main() -> None:
    print("| true T2 [T2N] | " + " | ".join(f"{f:g}" for f in TRUE_T2) + " |")
    print("|---|" + "---|" * len(TRUE_T2))
    for profile in PROFILES:
        cells = [case(profile, factor) for factor in TRUE_T2]
        print(f"| {profile}: max / final | " + " | ".join(f"{100 * a:.1f} / {100 * b:+.1f} %" for a, b in cells) + " |")


if __name__ == "__main__":
    main()
