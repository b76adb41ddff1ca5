"""The claims map: where the paper's claims hold over the settings the paper does not state.

A study with ``report: claims`` (``scenarios/claims.yaml``) varies what the paper leaves open
(true T2, R, P0 and Q of the filters, the evaluation window, the reference and the load) on a
base scenario that carries the paper's estimator configurations side by side on one plant run
(``scenarios/paper/claims_base.yaml``: estimators ``test1`` ... ``test4``, Tables 1 and 3, and
``n4`` ... ``n6``, Table 5). Every verdict is computed from the study's ``sweep.csv``:

per case (Eq. 15 errors of one run)
    ``table2``: each internal NEKF of test 1 has at least 1.5 times the MNEKF's error in all
    five variables; ``table4_third``: tests 2, 3 and 4 have a smaller T2 error than test 1;
    ``table4_order``: their T2 errors are ordered test 3 < test 4 < test 2; ``all``: the three
    at once. Each has a margin, positive where it holds (:func:`margins`), which the search
    (:mod:`cosim.studies.claims_search`) maximises;
per setting (the cases that differ only in the true T2), when the base has n4 ... n6 and
    the true-T2 axis spans the paper's interval [0.5, 6.5] T2N: the claims of Figure 5 (:func:`cosim.studies.figure5.claims`) on the error matrix over
    n = 2 ... 6 (test 1's set for n = 2, test 4's for n = 3) and the true T2;
per configuration
    ``figure4``: the fused T2 starts at the mean of the initial set (Eq. 14 with equal
    initial weights), computed by stepping each configuration once.

Outputs: ``claims_map.json`` (each claim: in how many cases or settings it holds, its
fraction along every axis, the two axes along which it varies most), ``claims_map.csv`` (the
verdicts and margins of every case) and ``claims_map.png`` (for every per-case claim, the
fraction of cases where it holds over its two most telling axes, the others marginalised).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..run.metrics import VARIABLES
from ..run.plots import save_figure, subplots
from .figure5 import T2_factor, claims as figure5_claims

TESTS = ("test1", "test2", "test3", "test4")
FIGURE5_SETS = {2: "test1", 3: "test4", 4: "n4", 5: "n5", 6: "n6"}  # n -> estimator (Table 5's sets)
CASE_CLAIMS = {
    "table2": "Table 2: every internal NEKF of test 1 has at least 1.5x the MNEKF's error in all five variables",
    "table4_third": "Table 4: a third filter lowers the T2 error (tests 2, 3 and 4 below test 1)",
    "table4_order": "Table 4: the T2 errors are ordered test 3 < test 4 < test 2",
    "all": "all three at once",
}
T2_AXIS = "plant.parameters.T2"
TABLE2_RATIO = 1.5


class ClaimsError(ValueError):
    """The study cannot be read as a claims map; the message says why."""


def margins(errors: dict[str, dict[str, float]]) -> dict[str, float]:
    """The margin of each per-case claim (log ratios; > 0 where it holds, ``table2`` >= 0).

    ``errors[label][variable]`` are one run's Eq. (15) errors, labels ``test1``,
    ``test1.NEKF1`` ... ``test4``.
    """
    members = [label for label in errors if label.startswith("test1.")]
    ratio = min(errors[m][v] / errors["test1"][v] for m in members for v in VARIABLES)
    dT2 = {t: errors[t]["T2"] for t in TESTS}
    out = {
        "table2": math.log(ratio / TABLE2_RATIO),
        "table4_third": -max(math.log(dT2[t] / dT2["test1"]) for t in ("test2", "test3", "test4")),
        "table4_order": min(math.log(dT2["test4"] / dT2["test3"]), math.log(dT2["test2"] / dT2["test4"])),
    }
    out["all"] = min(out.values())
    return out


def holds(margin: dict[str, float]) -> dict[str, bool]:
    """The verdicts of :func:`margins`: Table 2's ratio may equal 1.5, the others must be strict."""
    verdict = {"table2": margin["table2"] >= 0, "table4_third": margin["table4_third"] > 0,
               "table4_order": margin["table4_order"] > 0}
    verdict["all"] = all(verdict.values())
    return verdict


def figure4_starts(estimators) -> dict[str, dict]:
    """Each configuration's fused T2 after its first update on a drive at rest, against the
    mean of its initial set (Figure 4: 3.5, 4, 3 and 3.5 T2N for tests 1-4)."""
    out = {}
    for estimator in estimators:
        start = float(estimator.step(0.0, 0.0).T2)
        mean = float(np.mean(1.0 / estimator.initial_states[:, 4]))
        out[estimator.name] = {"start_s": start, "mean_of_initial_set_s": mean, "holds": abs(start / mean - 1) < 1e-9}
    return out


def _errors(row: dict, labels: list[str]) -> dict[str, dict[str, float]]:
    return {label: {v: float(row[f"{label}.{v}"]) for v in VARIABLES} for label in labels}


def used_columns(columns: list[str], axes: list[str]) -> list[str]:
    """What the claims are computed from, of a sweep's ``columns``: the status, the axes, and
    the errors of test 1's members (Table 2) and of every fused estimator (the other tests'
    members' columns, most of a claims study's, are not read)."""
    def used(column: str) -> bool:
        label, _, variable = column.rpartition(".")
        return variable in VARIABLES and (label in TESTS or label.startswith("test1.")
                                          or label in FIGURE5_SETS.values())
    return ["status", *axes, *(c for c in columns if c not in axes and used(c))]


def case_table(frame: pd.DataFrame, axes: list[str]) -> pd.DataFrame:
    """One row per finished case: its axis values, every claim's margin and verdict."""
    ok = frame[frame["status"] == "ok"]
    labels = sorted({c.rsplit(".", 1)[0] for c in ok.columns if c.startswith("test") and c.endswith(".T2")})
    missing = [t for t in TESTS if t not in labels]
    if missing:
        raise ClaimsError(f"a claims study needs the estimators {', '.join(TESTS)} (the paper's tests 1-4) in its "
                          f"base scenario; missing {', '.join(missing)}")
    rows = []
    for row in ok.to_dict("records"):  # plain dicts: a Series per row costs more than the claims
        margin = margins(_errors(row, labels))
        verdict = holds(margin)
        rows.append({**{a: row[a] for a in axes}, **{f"{c}.margin": margin[c] for c in CASE_CLAIMS},
                     **{c: verdict[c] for c in CASE_CLAIMS}})
    return pd.DataFrame(rows, columns=[*axes, *(f"{c}.margin" for c in CASE_CLAIMS), *CASE_CLAIMS])


def setting_table(frame: pd.DataFrame, axes: list[str], T2N: float) -> pd.DataFrame | None:
    """Figure 5's verdicts per setting (all axes but the true T2), or None when the study has
    no n4 ... n6 or its true-T2 axis does not span [0.5, 6.5] T2N (the claims are about the
    ends of that interval)."""
    ok = frame[frame["status"] == "ok"]
    if T2_AXIS not in axes or any(f"{label}.T2" not in ok.columns for label in FIGURE5_SETS.values()):
        return None
    factors = ok[T2_AXIS].map(lambda v: T2_factor(v, T2N))
    if not len(ok) or factors.min() > 0.5 + 1e-9 or factors.max() < 6.5 - 1e-9:
        return None
    others = [a for a in axes if a != T2_AXIS]
    rows = []
    for key, group in (ok.groupby(others, sort=False) if others else [((), ok)]):
        T2 = group[T2_AXIS].map(lambda v: T2_factor(v, T2N)).to_numpy()
        order = np.argsort(T2)
        error = pd.DataFrame([group[f"{label}.T2"].to_numpy()[order] for label in FIGURE5_SETS.values()],
                             index=list(FIGURE5_SETS), columns=T2[order])
        key = key if isinstance(key, tuple) else (key,)
        rows.append({**dict(zip(others, key)), **{v["claim"]: bool(v["holds"]) for v in figure5_claims(error)}})
    return pd.DataFrame(rows)


def marginal(table: pd.DataFrame, axes: list[str], claim: str) -> dict[str, dict[str, float]]:
    """The fraction of cases where ``claim`` holds at each value of each axis."""
    return {axis: {str(value): float(group[claim].mean()) for value, group in table.groupby(axis, sort=False)}
            for axis in axes if axis in table}


def telling_axes(fractions: dict[str, dict[str, float]]) -> list[str]:
    """The axes ordered by how much the claim's fraction changes along them (max - min)."""
    spread = {axis: max(values.values()) - min(values.values()) for axis, values in fractions.items() if values}
    return sorted(spread, key=lambda axis: -spread[axis])


def summarise(cases: pd.DataFrame, settings: pd.DataFrame | None, axes: list[str], starts: dict) -> dict:
    out = {}
    for claim, text in CASE_CLAIMS.items():
        fractions = marginal(cases, axes, claim)
        out[claim] = {"claim": text, "holds_in": int(cases[claim].sum()), "of": int(len(cases)), "unit": "cases",
                      "fraction": float(cases[claim].mean()) if len(cases) else math.nan,
                      "by_axis": fractions, "telling_axes": telling_axes(fractions)[:2]}
    if settings is not None:
        others = [a for a in axes if a != T2_AXIS]
        for claim in [c for c in settings.columns if c not in others]:
            fractions = marginal(settings, others, claim)
            out[f"figure5: {claim}"] = {"claim": f"Figure 5: {claim}", "holds_in": int(settings[claim].sum()),
                                        "of": int(len(settings)), "unit": "settings (over the true T2)",
                                        "fraction": float(settings[claim].mean()), "by_axis": fractions,
                                        "telling_axes": telling_axes(fractions)[:2]}
    start_holds = [s["holds"] for s in starts.values()]
    out["figure4"] = {"claim": "Figure 4: the fused T2 starts at the mean of the initial set (3.5, 4, 3, 3.5 T2N)",
                      "holds_in": int(sum(start_holds)), "of": len(start_holds), "unit": "configurations (any setting)",
                      "fraction": float(np.mean(start_holds)), "evidence": starts}
    return out


def claims_figure(stem: Path, cases: pd.DataFrame, summary: dict, formats=("png",)) -> list[Path]:
    """For each per-case claim a map of the fraction where it holds over its two most
    telling axes (the other axes marginalised)."""
    fig, axes = subplots((11, 9), 2, 2, squeeze=False)
    for ax, claim in zip(axes.flat, CASE_CLAIMS):
        pair = summary[claim]["telling_axes"]
        if len(pair) < 2:
            pair = (pair + [a for a in cases.columns if a not in pair])[:2]
        table = cases.pivot_table(index=pair[1], columns=pair[0], values=claim, aggfunc="mean")
        image = ax.imshow(table.to_numpy(dtype=float), vmin=0, vmax=1, cmap="RdYlGn", aspect="auto", origin="lower")
        ax.set_xticks(range(len(table.columns)), [_short(v) for v in table.columns], rotation=45, fontsize=7)
        ax.set_yticks(range(len(table.index)), [_short(v) for v in table.index], fontsize=7)
        ax.set_xlabel(pair[0], fontsize=8)
        ax.set_ylabel(pair[1], fontsize=8)
        ax.set_title(f"{claim}: holds in {summary[claim]['holds_in']} / {summary[claim]['of']}", fontsize=9)
    fig.suptitle("Where the paper's claims hold (the other axes marginalised)")
    fig.tight_layout(rect=(0, 0, 0.9, 0.96))
    fig.colorbar(image, ax=list(axes.flat), label="fraction of cases where the claim holds", shrink=0.6)
    return save_figure(fig, stem, formats)


def _short(value) -> str:
    text = str(value)
    return text if len(text) <= 14 else text[:13] + "…"


def report(folder: Path, study, base_document, formats=("png",)) -> dict:
    """The claims map of the sweep in ``folder`` (see the module docstring)."""
    from ..run.estimators import build_estimators, close_estimators
    from ..scenario import validate
    from .ledger import read_results, result_columns

    axes = [a for a in dict.fromkeys(list(study.axes) + [k for c in study.cases for k in c])]
    frame = read_results(folder, used_columns(result_columns(folder), axes))
    cases = case_table(frame, axes)
    scenario = validate(base_document)
    settings = setting_table(frame, axes, scenario.T2N)
    estimators = build_estimators(scenario, base_document)
    try:
        starts = figure4_starts([e for e in estimators if e.name in TESTS])
    finally:
        close_estimators(estimators)
    summary = summarise(cases, settings, axes, starts)
    cases.to_csv(folder / "claims_map.csv", index=False)
    (folder / "claims_map.json").write_text(json.dumps({"cases": int(len(cases)), "claims": summary}, indent=2) + "\n")
    if len(cases):
        claims_figure(folder / "claims_map", cases, summary, formats)
    _write_page(folder, len(cases), summary)
    return summary


def _write_page(folder: Path, cases: int, summary: dict) -> None:
    """``report.html`` of the claims study: each claim's share of cases and the map."""
    import html

    from ..run.report import embedded_figure, html_page

    body = [f"<h1>{html.escape(folder.name)}: the paper's claims over {cases} cases</h1><ul>",
            *[f"<li>{html.escape(line)}</li>" for line in lines(summary)], "</ul>"]
    if (folder / "claims_map.png").is_file():
        body.append(embedded_figure(folder / "claims_map.png"))
    body.append("<p>Every case with its verdicts and margins: <code>claims_map.csv</code>; the fractions: "
                "<code>claims_map.json</code>.</p>")
    (folder / "report.html").write_text(html_page(f"{folder.name}: claims report", body), encoding="utf-8")


def study_report(study_path: Path, folder: Path) -> dict:
    """:func:`report` for the claims study at ``study_path`` whose sweep wrote ``folder``."""
    from ..scenario import load_document
    from .study import load_study

    study, _ = load_study(study_path)
    base = load_document(Path(study_path).resolve().parent / study.base)
    return report(Path(folder), study, base, formats=study.outputs.figure_formats)


def lines(summary: dict) -> list[str]:
    """``holds in 10 / 72 cases (14 %): claim`` for each claim."""
    return [f"holds in {c['holds_in']} / {c['of']} {c['unit']} ({100 * c['fraction']:.0f} %): {c['claim']}"
            + (f"  [varies most along {', '.join(c['telling_axes'])}]" if c.get("telling_axes") else "")
            for c in summary.values()]
