"""Whether an identification is to be trusted: the checks at the end of a run.

A filter always returns a number; whether it is the load time constant is another matter.
At the end of a run each estimator's fused T2 is checked for two signs that it is not:

- **not settled**: over the last ``SETTLING_WINDOW`` seconds (at most the last fifth of the
  run) the fused T2 still spans more than ``SETTLED_SPAN`` of its final value;
- **members disagree**: a member's final T2 differs from the fused one by more than
  ``MEMBER_SPREAD``. Members that all saw the same data and still disagree have not
  converged, whatever their fusion says.

These are statements about the estimates alone, so they hold for recordings without a
known truth as well. Each finding is a sentence for the run's summary and ``run.json``.
"""

from __future__ import annotations

import numpy as np

SETTLING_WINDOW = 2.0  # s
SETTLED_SPAN = 0.03  # (max - min) / final of the fused T2 over the window
MEMBER_SPREAD = 0.10  # |member / fused - 1| at the end


def identification_warnings(time: np.ndarray, T2: dict[str, np.ndarray], estimators) -> list[str]:
    """The findings for each estimator; ``T2`` maps ``label -> T2 trajectory`` on ``time``."""
    found = []
    if len(time) < 2:
        return found
    window = min(SETTLING_WINDOW, 0.2 * (time[-1] - time[0]))
    tail = time >= time[-1] - window
    for estimator in estimators:
        fused = T2.get(estimator.name)
        if fused is None or not np.all(np.isfinite(fused[tail])):
            continue
        final = fused[-1]
        span = (fused[tail].max() - fused[tail].min()) / final
        if span > SETTLED_SPAN:
            found.append(f"{estimator.name}: T2 has not settled, it still moved by {100 * span:.1f} % of its final value "
                         f"over the last {window:g} s: the identification is not to be trusted yet")
        members = [label for label in estimator.labels if label != estimator.name and label in T2]
        spread = {label: T2[label][-1] / final - 1 for label in members}
        worst = max(spread, key=lambda label: abs(spread[label]), default=None)
        if worst is not None and abs(spread[worst]) > MEMBER_SPREAD:
            found.append(f"{estimator.name}: its members disagree, {worst} ends {100 * spread[worst]:+.0f} % from the "
                         f"fused T2: the identification is not to be trusted")
    return found
