"""The adaptive drive of the paper's Section 6 in one command: `cosim adaptive [SCENARIO]`.

The scenario (``scenarios/adaptive.yaml``) closes a speed controller FMU around the plant with
one estimator in the loop: the controller's inputs that name the estimator's outputs
(``MNEKF.T2``, ``MNEKF.w2`` ...) receive them one step later. The command runs the scenario
as written and its variants, each a set of ``--set`` overrides of the same file:

- ``MNEKF``: the scenario as written (the paper's multi-layer estimator in the loop);
- ``undetected``: where the scenario's MNEKF detects changes of the load (``changes:
  detect``, ``scenarios/adaptive_unannounced.yaml``), the same without detection;
- ``NEKF1`` ... ``NEKFn``: a single NEKF in the loop, started like member i of the MNEKF, with
  the same filter settings and ``changes`` (the rows of the paper's Table 8);
- ``ideal``: the controller given the true T2 and the true load speed, shaft and load torque
  (the best the loop can do with this controller);
- ``fixed``: the controller's T2 held at T2N, the estimator's states still fed to it (no
  adaptation, everything else equal).

What it writes (``--out``, default ``results/adaptive/``), each run in its own folder:

- ``table8.csv`` / ``adaptive.json``: per run, the speed errors against the ideal run,
  ``Δw1 = mean |w1 - w1_ideal|`` and ``Δw2`` (how much the loop loses to its estimator), the
  estimator's own errors (Eq. 15) of w1 and w2, both also relative to the MNEKF run (Table 8's
  layout, the MNEKF run = 100 %), and the times to identify T2 within ``WITHIN`` (5 %) of the
  truth for good: after the first speed transient and after the known change of T2;
- ``figure8.png``: w1, w2, ms, me and T2/T2N of the MNEKF run and of the single NEKF started
  like the member that is never reset (the paper's NEKF2), the ideal run as a thin line.
"""

from __future__ import annotations

import csv
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..run import run_scenario
from ..run.plots import mark_changes, save_figure, subplots
from ..scenario import ScenarioError, load_scenario

WITHIN = 0.05  # identified: |T2 / T2_true - 1| <= 5 %
FIELDS = ("w1", "w2", "ms", "mL", "T2")


@dataclass(frozen=True)
class Variant:
    name: str
    what: str
    overrides: tuple[str, ...]
    estimator: str | None  # the estimator in the loop (None: the ideal run)
    T2_feeds_loop: bool = True  # False: the estimator's T2 is identified but the controller is not given it


def _flow(value) -> str:
    return yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()


def loop_estimator(scenario, document) -> tuple[str, dict[tuple[int, str], str]]:
    """The one estimator in the loop and the controller inputs fed by it:
    ``(component index, FMU input) -> field`` (``T2``, ``w2`` ...)."""
    names = {e.name for e in scenario.estimators}
    fed: dict[tuple[int, str], str] = {}
    used = set()
    for i, component in enumerate(scenario.components):
        for variable, mapping in component.inputs.items():
            owner, _, field = mapping.source.partition(".")
            if owner in names and field in FIELDS:
                fed[(i, variable)] = field
                used.add(owner)
    if len(scenario.estimators) != 1 or len(used) != 1:
        raise document.error(("components",), "expected one estimator whose outputs (NAME.T2, NAME.w2 ...) feed a "
                             f"component's inputs, the loop of `cosim adaptive`; found estimators {sorted(names)}, "
                             f"in the loop {sorted(used)}")
    return used.pop(), fed


def variants(scenario, document) -> list[Variant]:
    """The runs of the study, each as overrides of the scenario (see the module docstring)."""
    name, fed = loop_estimator(scenario, document)
    spec = scenario.estimators[0]
    if spec.type != "MNEKF":
        raise document.error(("estimators", 0, "type"), "expected MNEKF, the estimator whose members the single "
                             "NEKFs of the study start like")
    T2_parameter = scenario.truth.T2
    if not isinstance(T2_parameter, str):
        raise document.error(("truth", "T2"), "expected the name of the plant's T2 parameter (the ideal run is "
                             "given the true T2, events included)")
    filter_spec = spec.filter.model_dump(mode="json", exclude_unset=True)

    def rewire(target: str, mapping: dict[str, str]) -> list[str]:
        return [f"components[{i}].inputs.{variable}={mapping.get(field, f'{target}.{field}')}"
                for (i, variable), field in fed.items()]

    runs = [Variant(name, "the scenario as written", (), name)]
    if spec.changes == "detect":  # what the detection of unannounced changes buys the loop
        runs.append(Variant("undetected", f"{name} without change detection (changes: off)",
                            ("estimators[0].changes=off",), name))
    for m, initial in enumerate(spec.initial_T2, start=1):
        single = {"name": f"NEKF{m}", "type": "NEKF", "initial_T2": initial, "filter": filter_spec,
                  "backend": spec.backend, "changes": spec.changes}
        runs.append(Variant(f"NEKF{m}", f"a single NEKF in the loop, started like {name}.NEKF{m}",
                            (f"estimators={_flow([single])}", *rewire(f"NEKF{m}", {})), f"NEKF{m}"))
    true_T2 = [[0.0, float(scenario.plant.parameters.get(T2_parameter, np.nan))]]
    true_T2 += [[e.time, e.set[T2_parameter]] for e in scenario.plant.events if T2_parameter in e.set]
    if not np.isfinite(true_T2[0][1]):
        raise document.error(("plant", "parameters"), f"expected the true T2 given as plant.parameters.{T2_parameter} "
                             "(the ideal run is given it)")
    truth = {"T2": "true_T2", "w2": "w2", "ms": "ms", "mL": scenario.truth.mL, "w1": "w1"}
    runs.append(Variant("ideal", "the controller given the true T2, load speed, shaft and load torque",
                        (f"signals.true_T2={_flow({'type': 'steps', 'initial': true_T2[0][1], 'steps': true_T2[1:]})}",
                         *rewire(name, truth)), None))
    runs.append(Variant("fixed", "the controller's T2 held at T2N, the estimator's states fed to it",
                        (f"signals.nominal_T2={_flow({'type': 'constant', 'value': scenario.T2N})}",
                         *rewire(name, {"T2": "nominal_T2"})), name, T2_feeds_loop=False))
    return runs


def identified_after(time: np.ndarray, T2: np.ndarray, truth: np.ndarray, start: float, end: float) -> float | None:
    """Seconds from ``start`` until T2 is within ``WITHIN`` of the truth for good (up to
    ``end``); None when it never is."""
    window = (time >= start) & (time < end)
    inside = np.abs(T2[window] / truth[window] - 1) <= WITHIN
    if not inside.size or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    first = 0 if not outside.size else outside[-1] + 1
    return float(time[window][first] - start)


def run_adaptive(path: Path, out: Path) -> dict:
    scenario, document = load_scenario(path)
    plan = variants(scenario, document)
    results = {}
    for variant in plan:
        try:
            result = run_scenario(path, variant.overrides, out=out / variant.name, figures=False)
        except ScenarioError as error:
            raise RuntimeError(f"variant {variant.name}: {error}") from None
        if not result.complete:
            raise RuntimeError(f"variant {variant.name} stopped early: {result.stop.message}")
        print(f"{variant.name}: {variant.what}: {result.summary().splitlines()[-1]}", flush=True)
        for problem in result.problems:  # named by the variant: every variant's estimator may be called MNEKF
            print(f"warning: {variant.name}: {problem}", file=sys.stderr, flush=True)
        results[variant.name] = result
    summary = _summary(scenario, plan, results)
    _write(out, summary)
    _figure8(out / "figure8", scenario, plan, results)
    return summary


def _summary(scenario, plan: list[Variant], results: dict) -> dict:
    ideal = results["ideal"].columns
    time, truth = ideal["time"], ideal["T2"]
    first = _first_transient(ideal)
    changes = sorted({float(e.time) for e in scenario.plant.events if scenario.truth.T2 in e.set})
    bounds = [first, *changes, float(time[-1]) + scenario.step]
    rows = {}
    for variant in plan:
        columns = results[variant.name].columns
        row = {"what": variant.what, "T2_feeds_loop": variant.T2_feeds_loop and variant.estimator is not None}
        for v in ("w1", "w2"):
            row[f"tracking_{v}"] = float(np.mean(np.abs(columns[v] - ideal[v])))
        if variant.estimator is not None:
            errors = results[variant.name].absolute[variant.estimator]
            row["estimation_w1"], row["estimation_w2"] = errors["w1"], errors["w2"]
            T2 = columns[f"{variant.estimator}.T2"]
            row["identified_after_s"] = [identified_after(time, T2, truth, a, b) for a, b in zip(bounds, bounds[1:])]
        rows[variant.name] = row
    reference = rows[plan[0].name]
    for row in rows.values():
        for key in ("tracking_w1", "tracking_w2", "estimation_w1", "estimation_w2"):
            if key in row and reference.get(key):
                row[f"{key}_percent"] = 100.0 * row[key] / reference[key]
    return {"scenario": scenario.name, "reference": plan[0].name, "first_transient_s": first, "changes_s": changes,
            "within": WITHIN, "runs": rows}


def _first_transient(columns: dict) -> float:
    """The first instant the speed reference leaves its initial value."""
    reference = columns.get("speed_reference")
    if reference is None:
        return float(columns["time"][0])
    moved = np.flatnonzero(reference != reference[0])
    return float(columns["time"][moved[0]]) if moved.size else float(columns["time"][0])


def table(summary: dict) -> str:
    """Table 8's layout: Δw1, Δw2 against the ideal run and the estimators' own, and the
    times to identify T2, one line per run."""
    width = max(8, *(len(name) for name in summary["runs"]))
    lines = [f"{'':<{width}}{'Δw1 (vs ideal)':>16}{'δ [%]':>9}{'Δw2 (vs ideal)':>16}{'δ [%]':>9}"
             f"{'Δw1 (est.)':>12}{'δ [%]':>9}{'Δw2 (est.)':>12}{'δ [%]':>9}   T2 within 5 % after"]
    for name, row in summary["runs"].items():
        cells = ""
        for key, width in (("tracking_w1", 16), ("tracking_w2", 16), ("estimation_w1", 12), ("estimation_w2", 12)):
            value, percent = row.get(key), row.get(f"{key}_percent")
            cells += (f"{value:{width}.3e}" if value is not None else f"{'-':>{width}}")
            cells += (f"{percent:9.2f}" if percent is not None else f"{'-':>9}")
        times = row.get("identified_after_s")
        when = "" if times is None else ", ".join("never" if t is None else f"{t:.3f} s" for t in times)
        if times is not None and not row.get("T2_feeds_loop", True):
            when += " (identified, not used by the loop)"
        lines.append(f"{name:<{width}}{cells}   {when}")
    return "\n".join(lines)


def _write(out: Path, summary: dict) -> None:
    (out / "adaptive.json").write_text(json.dumps(summary, indent=2) + "\n")
    keys = ["tracking_w1", "tracking_w1_percent", "tracking_w2", "tracking_w2_percent", "estimation_w1",
            "estimation_w1_percent", "estimation_w2", "estimation_w2_percent"]
    with open(out / "table8.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        periods = len(summary["changes_s"]) + 1
        writer.writerow(["run", *keys, *[f"identified_after_s_{p}" for p in range(periods)]])
        for name, row in summary["runs"].items():
            times = row.get("identified_after_s") or [None] * periods
            writer.writerow([name, *[row.get(k, "") for k in keys], *["" if t is None else t for t in times]])


def _detected_changes(folder: Path, estimator: str) -> list[float]:
    """The times of the changes the run's estimator detected (its run.json), none without detection."""
    identification = json.loads((folder / "run.json").read_text()).get("identification", {})
    return [c["time"] for c in identification.get("changes", {}).get(estimator, []) if c["confirmed"]]


def _figure8(stem: Path, scenario, plan: list[Variant], results: dict) -> list[Path]:
    """Figure 8's panels for the MNEKF run and the single NEKF of the never-reset member."""
    spec = scenario.estimators[0]
    reset = {f for r in spec.resets for f in r.filters}
    kept = next((m for m in range(1, len(spec.initial_T2) + 1) if m not in reset), 1)
    # the MNEKF drawn over the others, the single NEKF dashed: where the two coincide (a
    # detecting NEKF follows the changes as the MNEKF does) both stay visible
    shown = [(f"NEKF{kept}", results[f"NEKF{kept}"], f"NEKF{kept}", "C0", "--")]
    if "undetected" in results:  # the same MNEKF without change detection
        shown.append((f"{plan[0].name} (changes: off)", results["undetected"], plan[0].estimator, "C1", "-"))
    shown.append((plan[0].name, results[plan[0].name], plan[0].estimator, "C3", "-"))
    ideal = results["ideal"].columns
    panels = (("w1", "ω1 [pu]"), ("w2", "ω2 [pu]"), ("ms", "ms [pu]"), ("me", "me [pu]"), ("T2", "T2/T2N [-]"))
    fig, axes = subplots((8, 11), len(panels), 1, sharex=True)
    for ax, (variable, label) in zip(axes, panels):
        if variable == "T2":
            ax.plot(ideal["time"], ideal["T2"] / scenario.T2N, color="0.4", lw=1.0, label="true T2")
            for name, result, estimator, color, style in shown:
                ax.plot(result.columns["time"], result.columns[f"{estimator}.T2"] / scenario.T2N, color=color,
                        lw=1.0, ls=style, label=f"{name} in the loop")
            mark_changes(ax, _detected_changes(stem.parent / plan[0].name, plan[0].estimator))
        else:
            if variable in ("w1", "w2") and "speed_reference" in ideal:
                ax.plot(ideal["time"], ideal["speed_reference"], color="0.75", lw=0.8, label="reference")
            ax.plot(ideal["time"], ideal[variable], color="0.4", lw=0.8, ls="--", label="ideal")
            for name, result, _, color, style in shown:
                ax.plot(result.columns["time"], result.columns[variable], color=color, lw=1.0, ls=style,
                        label=f"{name} loop")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{scenario.name}: the adaptive drive with the MNEKF\nand with a single NEKF in the loop")
    fig.tight_layout()
    return save_figure(fig, stem)
