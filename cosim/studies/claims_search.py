"""Two searches over the settings the paper does not state, on the claims map's base scenario.

- **all claims at once**: the settings that maximise the smallest margin of the per-case
  claims (:func:`cosim.studies.claims.margins`: Table 2's ratio, Table 4's third filter and
  its order; positive where a claim holds), so where all three hold together if such
  settings exist, and otherwise the closest the search gets;
- **the paper's numbers**: the settings whose errors come closest to the paper's absolute
  Table 2 (test 1's MNEKF and both internal NEKFs) and Table 4 (tests 2-4), measured as the
  root mean square of ``log10(ours / paper)`` over those 30 numbers.

Both are scipy's differential evolution (seeded, so a rerun gives the same result) over
:data:`PARAMETERS`, each evaluation one plant run and a replay of the four configurations
(:func:`cosim.studies.sweep.simulate_trajectory`, :func:`~cosim.studies.sweep.replay_estimator`).
Each result is written as a scenario file (the base with the settings found) beside
``search.json``.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..run.metrics import VARIABLES
from ..scenario import load_document
from .claims import TESTS, holds, margins
from ..progress import Progress
from .study import Case, case_scenario
from .sweep import replay_estimator, replayed_columns, simulate_trajectory


@dataclass(frozen=True)
class Parameter:
    name: str
    key: str  # a study key (`cosim run --set` syntax)
    low: float
    high: float
    log: bool  # searched as log10

    def value(self, x: float, T2N: float, step: float):
        """The scenario value of the searched coordinate ``x``."""
        if self.log:
            return float(10.0**x)
        if self.key == "plant.parameters.T2":
            return f"{x:.4f} T2N"
        if self.key == "duration":
            return float(round(x / step) * step)
        return float(x)


PARAMETERS = (
    Parameter("true T2 [T2N]", "plant.parameters.T2", 0.5, 6.5, False),
    Parameter("R", "estimators[*].filter.R", -6.0, -0.5, True),
    Parameter("P0 of 1/T2", "estimators[*].filter.P0[4]", -3.0, 1.5, True),
    Parameter("Q of 1/T2", "estimators[*].filter.Q[4]", -10.0, -5.0, True),
    Parameter("Q of the load torque", "estimators[*].filter.Q[3]", -6.0, -2.0, True),
    Parameter("window [s]", "duration", 3.0, 12.0, False),
)

# The paper's absolute errors (Eq. 15): Table 2 (test 1) and Table 4 (tests 2-4).
PAPER = {
    "test1": {"w1": 1.35e-3, "w2": 4.37e-3, "ms": 2.48e-2, "mL": 3.61e-2, "T2": 3.30e-2},
    "test1.NEKF1": {"w1": 3.20e-3, "w2": 7.78e-3, "ms": 5.53e-2, "mL": 6.61e-2, "T2": 8.27e-2},
    "test1.NEKF2": {"w1": 2.90e-3, "w2": 9.88e-3, "ms": 5.80e-2, "mL": 8.05e-2, "T2": 8.27e-2},
    "test2": {"w1": 1.55e-3, "w2": 4.30e-3, "ms": 2.71e-2, "mL": 3.08e-2, "T2": 2.86e-2},
    "test3": {"w1": 1.46e-3, "w2": 3.91e-3, "ms": 2.61e-2, "mL": 3.23e-2, "T2": 2.27e-2},
    "test4": {"w1": 1.55e-3, "w2": 4.18e-3, "ms": 2.70e-2, "mL": 3.16e-2, "T2": 2.62e-2},
}


class Evaluator:
    """The paper's configurations on one plant run with the given settings."""

    def __init__(self, base_file: Path):
        self.base_file = Path(base_file).resolve()
        self.base = load_document(self.base_file)
        scenario, _ = case_scenario(self.base, Case(0, {}, ""))
        self.T2N, self.step = scenario.T2N, scenario.step
        self.evaluations = 0

    def values(self, x) -> dict:
        return {p.key: p.value(v, self.T2N, self.step) for p, v in zip(PARAMETERS, x)}

    def errors(self, values: dict) -> dict[str, dict[str, float]]:
        scenario, _ = case_scenario(self.base, Case(0, values, ""))
        specs = [spec for spec in scenario.estimators if spec.name in TESTS]
        trajectory = simulate_trajectory(str(self.base_file), values, replayed_columns(specs))
        errors = {}
        for spec in specs:
            spec_json = json.dumps(spec.model_dump(mode="json", by_alias=True), sort_keys=True)
            errors.update(replay_estimator(spec_json, scenario.step, scenario.T2N, str(self.base_file.parent),
                                           [trajectory])[0])
        self.evaluations += 1
        return errors

    def claims_objective(self, x) -> float:
        """Minus the smallest margin: below 0 where all three claims hold."""
        try:
            return -margins(self.errors(self.values(x)))["all"]
        except (RuntimeError, ValueError, ZeroDivisionError):
            return 10.0  # a diverged filter or a failed plant: far from anything the paper shows

    def paper_distance(self, x) -> float:
        try:
            return distance(self.errors(self.values(x)))
        except (RuntimeError, ValueError, ZeroDivisionError):
            return 10.0


def distance(errors: dict[str, dict[str, float]]) -> float:
    """RMS of log10(ours / paper) over the paper's Table 2 and Table 4 absolute errors."""
    logs = [math.log10(errors[label][v] / PAPER[label][v]) for label in PAPER for v in VARIABLES]
    return float(np.sqrt(np.mean(np.square(logs))))


def search(base_file: Path, out: Path, budget: int = 12, seed: int = 1, popsize: int = 12) -> dict:
    """Both searches; ``budget`` generations of differential evolution each, a population of
    ``popsize`` per parameter (rounded up to a power of two by the Sobol start)."""
    from scipy.optimize import differential_evolution

    evaluator = Evaluator(base_file)
    bounds = [(p.low, p.high) for p in PARAMETERS]
    results = {}
    for name, objective in (("all_claims", evaluator.claims_objective), ("paper_numbers", evaluator.paper_distance)):
        start = evaluator.evaluations
        progress = Progress(budget, f"search {name}", None, unit="generations")

        def generation(intermediate_result) -> None:
            progress.advance()

        found = differential_evolution(objective, bounds, seed=seed, maxiter=budget, popsize=popsize, tol=0, polish=False,
                                       init="sobol", updating="immediate", callback=generation)
        values = evaluator.values(found.x)
        errors = evaluator.errors(values)
        margin = margins(errors)
        results[name] = {
            "settings": {p.name: values[p.key] for p in PARAMETERS},
            "keys": values,
            "margins": margin,
            "holds": holds(margin),
            "distance_to_paper_log10_rms": distance(errors),
            "errors": errors,
            "evaluations": evaluator.evaluations - start,
            "scenario": str(_write_scenario(evaluator.base, values, out / f"best_{name}.yaml", name)),
        }
    (out / "search.json").write_text(json.dumps(results, indent=2) + "\n")
    return results


def _write_scenario(base, values: dict, path: Path, what: str) -> Path:
    """The base scenario with the settings found, paths absolute, as a file that runs."""
    from ..run.outputs import resolved_scenario

    scenario, document = case_scenario(base, Case(0, values, ""))
    data = resolved_scenario(scenario, document)
    data["name"] = f"claims_best_{what}"
    data["description"] = f"The settings found by the claims search ({what}); a paper comparison, not for identification"
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ("# NOT A SETTING FOR IDENTIFICATION: written by `cosim claims` (cosim/studies/claims_search.py),\n"
              f"# the settings of the search '{what}' on {Path(base.file).name}.\n")
    path.write_text(header + yaml.safe_dump(copy.deepcopy(data), sort_keys=False))
    return path


def lines(results: dict) -> list[str]:
    out = []
    for name, result in results.items():
        settings = ", ".join(f"{k} = {_show(v)}" for k, v in result["settings"].items())
        verdict = ", ".join(f"{k} {'holds' if v else 'fails'}" for k, v in result["holds"].items())
        out.append(f"{name}: {settings}; {verdict}; smallest margin {result['margins']['all']:+.3f}; "
                   f"distance to the paper's numbers {result['distance_to_paper_log10_rms']:.3f} (log10 RMS); "
                   f"{result['evaluations']} evaluations; {result['scenario']}")
    return out


def _show(value) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)
