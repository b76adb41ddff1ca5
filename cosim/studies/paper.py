"""The paper's tests 1-4 in one command: `cosim paper-tests [--variant slow]`.

Runs ``scenarios/test1.yaml`` ... ``test4.yaml`` (the identification settings), or with
``--variant slow`` ``scenarios/paper/test1_slow.yaml`` ... (the slow filters under which
the paper's Table 2 ordering shows), prints each run's Table-2-style table, then the layout
of the paper's Table 4 (the MNEKF's errors in tests 2-4 relative to test 1), draws Figure 4
(the four fused T2 transients on one axis) and writes the claims' verdicts.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..run import run_scenario
from ..run.metrics import VARIABLES
from ..run.plots import figure4

TESTS = ("test1", "test2", "test3", "test4")
VARIANTS = {"identification": "{test}.yaml", "slow": "paper/{test}_slow.yaml"}


def scenario_file(scenarios: Path, test: str, variant: str = "identification") -> Path:
    """The scenario of one of the paper's tests in a variant (see ``VARIANTS``)."""
    return scenarios / VARIANTS[variant].format(test=test)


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


def claims(results: dict, estimator: str = "MNEKF") -> list[dict]:
    """The paper's claims on tests 1-4, each with its verdict computed from the runs.

    Table 2: each internal NEKF of test 1 is at least 1.5x the MNEKF's error in all five
    variables (the paper's ratios are 1.78-2.5); Table 4: a third filter lowers the T2 error
    (each of tests 2-4 below test 1), and the order test 3 < test 4 < test 2; Figure 4: the
    fused T2 starts at the mean of each initial set (3.5, 4, 3, 3.5 T2N).
    """
    test1 = results["test1"].absolute
    ratios = {f"{member}.{v}": test1[member][v] / test1[estimator][v] for member in test1 if member != estimator
              for v in VARIABLES}
    dT2 = {test: result.absolute[estimator]["T2"] for test, result in results.items()}
    starts = {test: float(result.columns[f"{estimator}.T2"][0] / result.scenario.T2N) for test, result in results.items()}
    expected_starts = {"test1": 3.5, "test2": 4.0, "test3": 3.0, "test4": 3.5}
    rounded = lambda d: {k: float(f"{v:.4g}") for k, v in d.items()}  # noqa: E731
    return [
        {"claim": "Table 2: every internal NEKF of test 1 has at least 1.5x the MNEKF's error in all five variables",
         "holds": min(ratios.values()) >= 1.5, "evidence": {"smallest ratio": float(f"{min(ratios.values()):.4g}")}},
        {"claim": "Table 4: a third filter lowers the T2 error (tests 2, 3 and 4 below test 1)",
         "holds": all(dT2[t] < dT2["test1"] for t in ("test2", "test3", "test4")), "evidence": rounded(dT2)},
        {"claim": "Table 4: the T2 errors are ordered test 3 < test 4 < test 2",
         "holds": dT2["test3"] < dT2["test4"] < dT2["test2"], "evidence": rounded(dT2)},
        {"claim": "Figure 4: the fused T2 starts at the mean of the initial set (3.5, 4, 3, 3.5 T2N)",
         "holds": all(abs(starts[t] / expected_starts[t] - 1) < 1e-9 for t in starts), "evidence": rounded(starts)},
    ]


def run_paper_tests(scenarios: Path, out: Path, estimator: str = "MNEKF", variant: str = "identification") -> dict:
    absolute, runs, results = {}, [], {}
    for test in TESTS:
        result = run_scenario(scenario_file(scenarios, test, variant), out=out / test)
        print(f"== {test}")
        print(result.table())
        result.warn()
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
    verdicts = claims(results, estimator)
    (out / "claims.json").write_text(json.dumps(verdicts, indent=2) + "\n")
    print("== The paper's claims under these settings")
    for verdict in verdicts:
        print(f"{'holds' if verdict['holds'] else 'does not hold'}: {verdict['claim']} {verdict['evidence']}")
    print(f"Table 4, Figure 4 and claims.json written to {out}")
    return summary
