"""The paper's tests 1-4 in one command: `cosim paper-tests`.

Runs ``scenarios/test1.yaml`` ... ``test4.yaml``, prints each run's Table-2-style table,
then the layout of the paper's Table 4 (the MNEKF's errors in tests 2-4 relative to test
1), and draws Figure 4 (the four fused T2 transients on one axis).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..run import run_scenario
from ..run.metrics import VARIABLES
from ..run.plots import figure4

TESTS = ("test1", "test2", "test3", "test4")


def table4(absolute: dict[str, dict]) -> tuple[str, dict]:
    base = absolute["test1"]
    relative = {t: {v: 100.0 * (absolute[t][v] / base[v]) for v in VARIABLES} for t in absolute}
    lines = [f"{'':<16}" + "".join(f"{'Δ' + v:>11}" for v in VARIABLES)]
    for test, errors in absolute.items():
        lines.append(f"{'MNEKF (' + test + ')':<16}" + "".join(f"{errors[v]:11.3e}" for v in VARIABLES))
    lines.append(f"{'':<16}" + "".join(f"{'δ' + v + ' [%]':>11}" for v in VARIABLES))
    for test, errors in relative.items():
        lines.append(f"{'MNEKF (' + test + ')':<16}" + "".join(f"{errors[v]:11.2f}" for v in VARIABLES))
    return "\n".join(lines), relative


def run_paper_tests(scenarios: Path, out: Path, estimator: str = "MNEKF") -> dict:
    absolute, runs, results = {}, [], {}
    for test in TESTS:
        result = run_scenario(scenarios / f"{test}.yaml", out=out / test)
        print(f"== {test}")
        print(result.table())
        print(result.summary())
        if not result.complete:
            raise RuntimeError(f"{test} stopped early: {result.stop.message}")
        absolute[test] = result.absolute[estimator]
        runs.append((test, result.columns["time"], result.columns[f"{estimator}.T2"]))
        results[test] = result
    text, relative = table4(absolute)
    print("== Table 4: the MNEKF in tests 2-4 relative to test 1")
    print(text)
    first = results["test1"]
    figure4(out / "figure4", runs, (first.columns["time"], first.columns["T2"]), first.scenario.T2N,
            title="Fused T2 in the paper's tests 1-4")
    summary = {"absolute": absolute, "relative_to_test1_percent": relative}
    (out / "table4.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"Table 4 and Figure 4 written to {out}")
    return summary
