"""How well the default filter settings identify T2 on recordings nobody tuned them for.

    python tests/findings/identification.py      # prints the README's table (about 20 s)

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
(``estimators.fused_T2_std``: the members' covariances and their spread); a cell whose
two standard deviations exceed the run's limit (``cosim.run.trust.UNCERTAIN``, 10 %) is
marked "warned": the run says the data do not determine T2. A finding, not a test:
tests/test_identification.py asserts what must hold.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.run.trust import UNCERTAIN  # noqa: E402
from estimators import MNEKF, FilterConfig, fused_T2_std, measurement_noise_variance  # noqa: E402
from synthetic import T2N, drive  # noqa: E402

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
    std = fused_T2_std(1 / x4, np.sqrt(r.P_diag[-1, :, 4]) / x4**2, r.weights[-1])
    return float(np.abs(error[d.time >= first + 0.5]).max()), float(error[-1]), 2 * std / r.T2[-1]


def main() -> None:
    print("| true T2 [T2N] | " + " | ".join(f"{f:g}" for f in TRUE_T2) + " |")
    print("|---|" + "---|" * len(TRUE_T2))
    for profile in PROFILES:
        cells = [case(profile, factor) for factor in TRUE_T2]
        print(f"| {profile}: max / final / 2σ | " + " | ".join(
            f"{100 * a:.1f} / {100 * b:+.1f} / {100 * c:.0f} %{' warned' if c > UNCERTAIN else ''}" for a, b, c in cells) + " |")


if __name__ == "__main__":
    main()
