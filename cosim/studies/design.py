"""`cosim design`: how many internal filters, and where to start them.

The paper leaves the number of internal filters to the designer, bounded by the required
identification quality and the computing power of the target. Given the interval in
which T2 may lie, the required identification error and a budget (a number of filters or
microseconds per step), this runs (or reads) the extended sweep over that interval —
n = 2 .. N members spread evenly over it as in the paper's Table 5, the true T2 on a
grid — measures the cost of one MNEKF step for each n on this machine, and recommends
the smallest n whose mean T2 error over the interval meets the requirement within the
budget.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from ..run.plots import save_figure, subplots
from .figure5 import matrices
from .ledger import read_results


@dataclass
class Option:
    n: int
    initial: list[float]  # multiples of T2N
    mean_error: float
    worst_error: float
    cost_us: float
    within_budget: bool
    meets_error: bool


def initial_sets(low: float, high: float, n: int) -> list[float]:
    """Table 5's rule: n values from the top of the interval to its bottom, evenly spaced."""
    return [round(float(v), 6) for v in np.linspace(high, low, n)]


def write_study(folder: Path, base: Path, low: float, high: float, max_filters: int, grid: int) -> Path:
    study = {
        "name": "design",
        "description": f"n = 2..{max_filters} filters over [{low}, {high}] T2N",
        "base": str(base.resolve()),
        "axes": {
            "estimators[0].initial_T2": [[f"{v:g} T2N" for v in initial_sets(low, high, n)]
                                         for n in range(2, max_filters + 1)],
            "plant.parameters.T2": {"from": low, "to": high, "count": grid, "unit": "T2N"},
        },
    }
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "design_study.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path


def step_cost(base: Path, n: int, low: float, high: float, samples: int = 1500) -> float:
    """Microseconds per online step of the base scenario's first estimator with n members."""
    from estimators import MNEKF

    from ..scenario import load_scenario

    scenario, _ = load_scenario(base)
    spec = scenario.estimators[0]
    config = spec.config(scenario.step)
    estimator = MNEKF(config, np.array(initial_sets(low, high, n)) * scenario.T2N, layer=spec.layer())
    rng = np.random.default_rng(0)
    u = np.repeat(rng.uniform(-2, 2, samples // 50 + 1), 50)[:samples]
    y = np.cumsum(rng.normal(0, 0.01, samples))
    for k in range(100):
        estimator.step(u[k], y[k])
    start = time.perf_counter()
    for k in range(samples):
        estimator.step(u[k], y[k])
    return (time.perf_counter() - start) / samples * 1e6


class DesignError(Exception):
    """The request cannot be answered from the cases given; the message says why."""


def check_origin(sweep_csv: Path, base: Path) -> None:
    """A sweep read with ``--sweep`` must have been run on the design's base scenario (its
    ``sweep.json`` says on which): the cases of another base answer for other filters."""
    try:
        origin = json.loads((sweep_csv.parent / "sweep.json").read_text())
    except (OSError, ValueError):
        raise DesignError(f"--sweep {sweep_csv}: no sweep.json of cosim beside it, so it is not known on which "
                          "base scenario it was run; give the folder of a cosim sweep") from None
    ran_on = origin.get("base") if isinstance(origin, dict) else None
    if ran_on is None or Path(ran_on).resolve() != Path(base).resolve():
        raise DesignError(f"--sweep {sweep_csv}: the sweep was run on {ran_on or 'an unknown base'}, not on --base "
                          f"{Path(base).resolve()} (study {origin.get('study') if isinstance(origin, dict) else '?'!r})")


def check_coverage(frame: pd.DataFrame, low: float, high: float, T2N: float) -> None:
    """A sweep read with ``--sweep`` must be the design sweep of this interval: true T2 over
    it and, for each n, the members spread over it (Table 5's rule); else its cases answer
    another question."""
    from .figure5 import SET_AXIS, T2_AXIS, T2_factor

    ok = frame[frame["status"] == "ok"]
    if ok.empty or T2_AXIS not in ok or SET_AXIS not in ok:
        raise DesignError(f"expected a sweep over {T2_AXIS} and {SET_AXIS} with finished cases")
    true = ok[T2_AXIS].map(lambda v: T2_factor(v, T2N))
    if true.min() > low + 1e-6 or true.max() < high - 1e-6:
        raise DesignError(f"the sweep's true T2 span [{true.min():g}, {true.max():g}] T2N, not the interval "
                          f"[{low:g}, {high:g}]: run the design without --sweep")
    for sets in ok[SET_AXIS].unique():
        members = [T2_factor(v, T2N) for v in json.loads(sets)]
        # (the study writes the sets with 6 significant digits)
        if not np.allclose(members, initial_sets(low, high, len(members)), rtol=1e-5, atol=1e-6):
            raise DesignError(f"the sweep's members {members} (n = {len(members)}) are not spread over "
                              f"[{low:g}, {high:g}] T2N: run the design without --sweep")


def evaluate(frame: pd.DataFrame, request: "DesignRequest", T2N: float) -> tuple[list[Option], Option | None, str]:
    base, low, high = request.base, request.low, request.high
    max_error, max_filters, max_us = request.max_error, request.max_filters, request.max_us
    error = matrices(frame, "MNEKF", T2N)["T2"]
    error = error.loc[:, (error.columns >= low - 1e-9) & (error.columns <= high + 1e-9)]
    options = []
    for n in error.index:
        cost = step_cost(base, int(n), low, high)
        within = (max_filters is None or n <= max_filters) and (max_us is None or cost <= max_us)
        row = error.loc[n].to_numpy()
        options.append(Option(int(n), initial_sets(low, high, int(n)), float(row.mean()), float(row.max()),
                              cost, within, float(row.mean()) <= max_error))
    feasible = [o for o in options if o.within_budget and o.meets_error]
    if feasible:
        choice = min(feasible, key=lambda o: o.n)
        reason = f"the smallest n with mean ΔT2 <= {max_error:g} within the budget"
    else:
        affordable = [o for o in options if o.within_budget]
        choice = min(affordable, key=lambda o: o.mean_error) if affordable else None
        reason = (f"no n reaches mean ΔT2 <= {max_error:g} within the budget; this is the most accurate one "
                  "that fits" if choice else "no n fits the budget")
    return options, choice, reason


def table(options: list[Option]) -> str:
    lines = [f"{'n':>2}  {'initial T2/T2N':<34} {'mean ΔT2':>9} {'worst ΔT2':>10} {'µs/step':>8}  budget  error"]
    for o in options:
        lines.append(f"{o.n:>2}  {', '.join(f'{v:g}' for v in o.initial):<34} {o.mean_error:9.3f} {o.worst_error:10.3f} "
                     f"{o.cost_us:8.1f}  {'yes' if o.within_budget else 'no':>6}  {'yes' if o.meets_error else 'no':>5}")
    return "\n".join(lines)


def figure(stem: Path, options: list[Option], choice: Option | None, max_error: float) -> list[Path]:
    fig, ax = subplots((7, 4.5))
    ns = [o.n for o in options]
    ax.plot(ns, [o.mean_error for o in options], "o-", label="mean ΔT2 over the interval")
    ax.plot(ns, [o.worst_error for o in options], "s--", label="worst ΔT2")
    ax.axhline(max_error, color="k", lw=0.8, ls=":", label="required")
    if choice is not None:
        ax.axvline(choice.n, color="C3", lw=1.0, label=f"recommended n = {choice.n}")
    ax.set_xlabel("number of internal filters n")
    ax.set_ylabel("ΔT2 [-]")
    ax.grid(True, alpha=0.3)
    cost = ax.twinx()
    cost.plot(ns, [o.cost_us for o in options], "^-", color="C2", label="cost per step")
    cost.set_ylabel("µs per MNEKF step (this machine)")
    lines = ax.get_legend_handles_labels()
    extra = cost.get_legend_handles_labels()
    ax.legend(lines[0] + extra[0], lines[1] + extra[1], fontsize=8, loc="upper center")
    ax.set_title("Identification error and cost against the number of filters")
    fig.tight_layout()
    return save_figure(fig, stem)


@dataclass(frozen=True)
class DesignRequest:
    """What the designer asks: the T2 interval (in T2N), the required mean T2 error, the
    budget, and how to get the sweep (read ``sweep_csv``, or run it on Dask)."""

    out: Path
    base: Path
    low: float
    high: float
    max_error: float
    max_filters: int | None = None
    max_us: float | None = None
    sweep_csv: Path | None = None
    search_up_to: int = 6
    grid: int = 25
    workers: int | None = None
    scheduler: str | None = None


def design(request: DesignRequest) -> dict:
    from ..scenario import load_scenario
    from .sweep import run_sweep

    r = request
    scenario, _ = load_scenario(r.base)
    sweep_csv = r.sweep_csv
    if sweep_csv is None:
        study = write_study(r.out, r.base, r.low, r.high, r.search_up_to, r.grid)
        sweep_csv = run_sweep(study, out=r.out, workers=r.workers, scheduler=r.scheduler).results
    else:
        check_origin(sweep_csv, r.base)
    try:
        frame = read_results(sweep_csv)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError, ValueError) as exc:
        raise DesignError(f"--sweep {sweep_csv}: not a sweep's results, sweep.csv or sweep/ ({exc})") from None
    check_coverage(frame, r.low, r.high, scenario.T2N)
    options, choice, reason = evaluate(frame, r, scenario.T2N)
    figure(r.out / "design", options, choice, r.max_error)
    summary = {
        "interval_T2N": [r.low, r.high],
        "required_mean_dT2": r.max_error,
        "budget": {"filters": r.max_filters, "us_per_step": r.max_us},
        "options": [o.__dict__ for o in options],
        "recommended": None if choice is None else choice.__dict__,
        "reason": reason,
        "sweep": str(sweep_csv),
    }
    (r.out / "design.json").write_text(json.dumps(summary, indent=2) + "\n")
    return {"table": table(options), "choice": choice, "reason": reason, "summary": summary}
