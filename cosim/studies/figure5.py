"""The extended test's report: error matrices over (n, true T2), Figure 5, and the paper's claims.

From ``sweep.csv`` of a study whose axes are the members' initial T2 sets (n = their
number) and the true T2: the matrix of the MNEKF's identification error for every n and
T2 (and of the other four variables), the three panels of the paper's Figure 5

    (a) T2 error over n and true T2 (heat map),
    (b) T2 error over n, averaged over the middle of the interval,
    (c) the best n for each true T2,

and a verdict on each of the paper's claims, with the numbers behind it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd

from ..run.metrics import VARIABLES
from ..run.plots import save_figure, subplots
from ..second_process import serve

T2_AXIS = "plant.parameters.T2"
SET_AXIS = "estimators[0].initial_T2"


def T2_factor(value, T2N: float) -> float:
    """A true-T2 axis value ("2 T2N", "2*T2N" or seconds) in multiples of T2N."""
    text = str(value)
    match = re.match(r"^\s*([-+0-9.eE]+)\s*\*?\s*T2N\s*$", text)
    return float(match.group(1)) if match else float(text) / T2N


def matrices(frame: pd.DataFrame, estimator: str = "MNEKF", T2N: float = 0.203):
    ok = frame[frame["status"] == "ok"].copy()
    ok["n"] = ok[SET_AXIS].map(lambda v: len(json.loads(v)))
    ok["T2_factor"] = ok[T2_AXIS].map(lambda v: T2_factor(v, T2N))
    result = {}
    for variable in VARIABLES:
        table = ok.pivot_table(index="n", columns="T2_factor", values=f"{estimator}.{variable}", aggfunc="mean")
        result[variable] = table.sort_index().sort_index(axis=1)
    return result


def claims(error: pd.DataFrame) -> list[dict]:
    """The paper's Figure-5 claims, each with whether it holds here and why."""
    ns = list(error.index)
    T2 = np.array(error.columns, dtype=float)
    values = error.to_numpy()
    mid = (T2 >= 2.0) & (T2 <= 5.0)
    mean_mid = values[:, mid].mean(axis=1)
    out = []
    few = values[[ns.index(n) for n in ns if n <= 3]].mean(axis=0)
    many = values[[ns.index(n) for n in ns if n >= 4]].mean(axis=0)
    share = float(np.mean(many < few))
    out.append({"claim": "more internal filters give better T2 identification in most of the range",
                "holds": share > 0.5,
                "evidence": f"n >= 4 beats n <= 3 (mean error) at {100 * share:.0f} % of the true T2 values"})
    drops = -np.diff(mean_mid)
    out.append({"claim": "the biggest drop in error is from two to three filters",
                "holds": bool(len(drops) > 1 and drops[0] == drops.max() and drops[0] > 0),
                "evidence": "mid-range (2-5 T2N) mean error by n: "
                            + ", ".join(f"n={n}: {e:.3f}" for n, e in zip(ns, mean_mid))})
    lowest = int(np.argmin(T2))
    best_low = ns[int(np.argmin(values[:, lowest]))]
    out.append({"claim": "nearest 0.5 T2N, two filters are best",
                "holds": best_low == 2,
                "evidence": f"at T2 = {T2[lowest]:g} T2N the best n is {best_low}"})
    nominal = int(np.argmin(np.abs(T2 - 1.0)))
    small = min(values[ns.index(n), nominal] for n in ns if n <= 3)
    large = [values[ns.index(n), nominal] for n in ns if n > 3]
    out.append({"claim": "near T2N, more than three filters give larger errors",
                "holds": bool(large) and all(v > small for v in large),
                "evidence": f"at T2 = {T2[nominal]:g} T2N: best of n <= 3 {small:.3f}, n > 3 "
                            + ", ".join(f"{v:.3f}" for v in large)})
    return out


def figure5(stem: Path, error: pd.DataFrame, title: str = "Extended test", formats=("png",)) -> list[Path]:
    ns = np.array(error.index)
    T2 = np.array(error.columns, dtype=float)
    values = error.to_numpy()
    fig, axes = subplots((15, 4.5), 1, 3)
    image = axes[0].pcolormesh(T2, ns, values, shading="nearest", cmap="viridis")
    fig.colorbar(image, ax=axes[0], label="ΔT2 [-]")
    axes[0].set_xlabel("true T2 / T2N")
    axes[0].set_ylabel("number of internal filters n")
    axes[0].set_title("(a) T2 error over n and true T2")
    mid = (T2 >= 2.0) & (T2 <= 5.0)
    axes[1].plot(ns, values[:, mid].mean(axis=1), "o-")
    axes[1].set_xticks(ns)  # n is a whole number
    axes[1].set_xlabel("number of internal filters n")
    axes[1].set_ylabel("mean ΔT2 over 2-5 T2N [-]")
    axes[1].set_title("(b) T2 error over n, mid range")
    axes[2].step(T2, ns[np.argmin(values, axis=0)], where="mid")
    axes[2].plot(T2, ns[np.argmin(values, axis=0)], "o")
    axes[2].set_xlabel("true T2 / T2N")
    axes[2].set_ylabel("best n")
    axes[2].set_yticks(ns)
    axes[2].set_title("(c) best n for each true T2")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, stem, formats)


def report(folder: Path, estimator: str = "MNEKF", T2N: float = 0.203, formats=("png",),
           cases: tuple[int, int] | None = None) -> dict:
    """Matrices, Figure 5 and the claims of the sweep in ``folder``; ``cases`` = (finished,
    total) marks the verdicts partial in claims.json when the sweep is not complete."""
    from .ledger import read_results  # here: the report process imports the schema only now

    frame = read_results(folder, ["status", SET_AXIS, T2_AXIS, *(f"{estimator}.{v}" for v in VARIABLES)])
    tables = matrices(frame, estimator, T2N)
    for variable, table in tables.items():
        table.to_csv(folder / f"matrix_{variable}.csv")
    verdicts = claims(tables["T2"])
    figure5(folder / "figure5", tables["T2"], title=f"{estimator}: T2 identification error (extended test)", formats=formats)
    finished, total = cases or (None, None)
    summary = {"partial": bool(cases and finished < total), "cases_finished": finished, "cases": total,
               "claims": verdicts}
    (folder / "claims.json").write_text(json.dumps(summary, indent=2) + "\n")
    _write_page(folder, estimator, tables, verdicts, summary)
    return {"tables": tables, "claims": verdicts}


def _write_page(folder: Path, estimator: str, tables: dict, verdicts: list[dict], summary: dict) -> None:
    """``report.html`` of the sweep: the claims with their evidence, Figure 5, the matrices."""
    import html

    from ..run.report import embedded_figure, frame_table, html_page

    body = [f"<h1>{html.escape(folder.name)}: {html.escape(estimator)} over n and the true T2</h1>"]
    if summary["partial"]:
        body.append(f"<p><strong>PARTIAL: {summary['cases_finished']} of {summary['cases']} cases finished; the "
                    "verdicts cover those only.</strong></p>")
    body += ["<h2>The paper's Figure-5 claims here</h2><ul>",
             *[f"<li><strong>{'holds' if v['holds'] else 'does not hold'}</strong>: {html.escape(v['claim'])} "
               f"({html.escape(v['evidence'])})</li>" for v in verdicts], "</ul>"]
    if (folder / "figure5.png").is_file():
        body.append(embedded_figure(folder / "figure5.png"))
    for variable in sorted(tables, key=lambda v: v != "T2"):  # T2 first: what the figure shows
        table = tables[variable]
        body += [f"<h2>Mean absolute error of {html.escape(variable)} (rows n, columns true T2 / T2N)</h2>",
                 frame_table(table)]
    (folder / "report.html").write_text(html_page(f"{folder.name}: sweep report", body), encoding="utf-8")


def _prepare() -> None:
    """What the report needs beyond pandas, imported while the sweep runs (``cosim sweep``
    starts this module as its second process, :mod:`cosim.second_process`)."""
    import matplotlib.figure  # noqa: F401
    from matplotlib.backends import backend_agg  # noqa: F401


def _work(job: dict) -> dict:
    cases = tuple(job["cases"]) if job.get("cases") else None
    return {"claims": report(Path(job["folder"]), formats=tuple(job["formats"]), cases=cases)["claims"]}


if __name__ == "__main__":
    serve(_prepare, _work)
