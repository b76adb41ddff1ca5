"""Where the adaptive drive identifies T2, and where the paper's reset scheme falls short.

    python tests/findings/adaptive.py      # prints the documentation's table (about 15 s)

``scenarios/adaptive.yaml`` (Table 7's MNEKF in the loop, NEKF1 and NEKF3 reset at the known
change at 3 s, NEKF2 running on) with the true T2 before and after the change varied. Each
row: the seconds until the fused T2 is within 5 % of the truth for good, after the first
speed transient and after the change ("never": not by the end of that stretch), the fused
T2's error at the end, each member's, and whether the run warns (cosim.run.trust). A
finding, not a test: tests/test_adaptive.py asserts what must hold.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from cosim.run import run_scenario  # noqa: E402
from cosim.studies.adaptive import identified_after  # noqa: E402

PAIRS = ((0.5, 2.0), (1.0, 4.0), (2.0, 4.0), (3.0, 6.5), (2.0, 1.0), (4.0, 1.0), (6.5, 0.5))  # x T2N


def _seconds(value) -> str:
    return "never" if value is None else f"{value:.2f}"


def main() -> None:
    print("| true T2 before → after [T2N] | within 5 % after the first transient [s] | after the change [s] "
          "| fused T2 at the end | NEKF1, NEKF2, NEKF3 at the end | warned |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        for before, after in PAIRS:
            result = run_scenario(ROOT / "scenarios" / "adaptive.yaml",
                                  [f"plant.parameters.T2={before} T2N", f"plant.events[0].set.T2={after} T2N"],
                                  out=Path(folder) / f"{before}-{after}", figures=False)
            c, change = result.columns, result.scenario.plant.events[0].time
            t, truth = c["time"], c["T2"]
            first = identified_after(t, c["MNEKF.T2"], truth, 0.05, change)
            second = identified_after(t, c["MNEKF.T2"], truth, change, t[-1] + result.scenario.step)
            members = ", ".join(f"{100 * (c[f'MNEKF.NEKF{i}.T2'][-1] / truth[-1] - 1):+.1f}" for i in (1, 2, 3))
            warned = "yes" if any("trusted" in p for p in result.problems) else "no"
            print(f"| {before:g} → {after:g} | {_seconds(first)} | {_seconds(second)} "
                  f"| {100 * (c['MNEKF.T2'][-1] / truth[-1] - 1):+.1f} % | {members} % | {warned} |")


if __name__ == "__main__":
    from published import recorded

    with recorded(__file__):
        main()
