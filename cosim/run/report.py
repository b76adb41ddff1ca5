"""``report.html``: one self-contained page of a run (or of a study), to open offline in
any browser.

A run's page: the summary first (complete or not, each estimator's T2 with its band, the
truth where known, whether the model fits), then the warnings, the identification's
figures, the metrics of Eq. (15)-(16), the figures (embedded PNG), and the scenario as run,
folded away. Nothing is fetched: no script, no style sheet, no font from elsewhere.
:func:`html_page`, :func:`embedded_figure` and :func:`frame_table` build the studies' pages
(``cosim sweep``: Figure 5 and its matrices; claims: the map and the verdicts).
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from . import metrics as metrics_module

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70rem; margin: 2rem auto; padding: 0 1rem; color: #222; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.15rem; margin-top: 2rem; border-bottom: 1px solid #ccc; }
.verdict { padding: 0.6rem 1rem; border-radius: 4px; margin: 1rem 0; }
.trusted { background: #e6f4ea; border-left: 6px solid #1e8e3e; }
.untrusted { background: #fce8e6; border-left: 6px solid #d93025; }
.estimate { font-family: ui-monospace, monospace; font-size: 1.05rem; margin: 0.3rem 0; }
table { border-collapse: collapse; margin: 0.5rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: right; }
th:first-child, td:first-child { text-align: left; }
img { display: block; width: 100%; max-width: 1080px; height: auto; border: 1px solid #eee; margin: 0.5rem 0; }
pre { background: #f6f6f6; padding: 0.8rem; overflow-x: auto; font-size: 0.8rem; }
li { margin: 0.3rem 0; }
.wide { overflow-x: auto; }
"""


def html_page(title: str, body: list[str]) -> str:
    """A whole page: ``title`` and the HTML fragments of ``body``, with the style inlined."""
    e = html.escape
    return "\n".join(["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
                      f"<title>{e(title)}</title><style>{STYLE}</style></head><body>", *body,
                      "</body></html>"]) + "\n"


def embedded_figure(path: Path) -> str:
    """A PNG figure as an ``<img>`` carrying its bytes (no file beside the page needed)."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(path.name)}</figcaption></figure>")


def frame_table(frame, number_format: str = "{:.3g}") -> str:
    """A pandas DataFrame as a table, its index as the first column."""
    return f'<div class="wide">{frame.to_html(float_format=number_format.format, border=0, na_rep="—")}</div>'


def write_report(folder: Path, status: dict, metrics: dict, identified: list[str], resolved_yaml: str,
                 figure_paths: list[Path]) -> Path:
    """Write ``folder/report.html`` from what the run wrote; returns its path."""
    path = folder / "report.html"
    path.write_text(report_html(status, metrics, identified, resolved_yaml, figure_paths), encoding="utf-8")
    return path


def report_html(status: dict, metrics: dict, identified: list[str], resolved_yaml: str,
                figure_paths: list[Path]) -> str:
    e = html.escape
    identification = status.get("identification", {})
    trusted = identification.get("trusted", True) and status["complete"]
    if not status["complete"]:
        stopped = status["stopped"]
        headline = f"Incomplete: stopped at {stopped['time']:g} s (sample {stopped['sample']}): {stopped['message']}"
    elif identification.get("warnings"):
        headline = "Not to be trusted: see the warnings below"
    else:
        headline = "Complete; the end-of-run checks found nothing against the identification"
    parts = [
        f"<h1>{e(status['scenario'])}</h1>",
        f"<p>{status['samples_recorded']} of {status['samples_planned']} samples of {status['step']:g} s "
        f"({max(status['samples_recorded'] - 1, 0) * status['step']:.3f} s simulated) in {status['wall_time_s']:.2f} s; "
        f"scenario <code>{e(status['scenario_file'])}</code></p>",
        f'<div class="verdict {"trusted" if trusted else "untrusted"}"><strong>{e(headline)}</strong>',
        *[f'<div class="estimate">{e(line)}</div>' for line in identified],
        "</div>",
    ]
    if status["problems"]:
        parts += ["<h2>Warnings</h2><ul>", *[f"<li>{e(p)}</li>" for p in status["problems"]], "</ul>"]
    parts += _identification(identification)
    parts += _metrics(metrics)
    if figure_paths:
        parts.append("<h2>Figures</h2>")
        parts += [embedded_figure(figure) for figure in figure_paths if figure.suffix == ".png"]
    parts += ["<h2>Scenario as run</h2>", "<details><summary>scenario.resolved.yaml</summary>",
              f"<pre>{e(resolved_yaml)}</pre></details>",
              f"<p><small>{e(_versions(status.get('versions', {})))}</small></p>"]
    return html_page(f"{status['scenario']}: cosim run report", parts)


def _identification(identification: dict) -> list[str]:
    estimates = identification.get("T2") or {}
    if not estimates:
        return []
    innovations = (identification.get("innovations") or {}).get("estimators", {})
    rows = ["<h2>Identification</h2>", "<table><tr><th>estimator</th><th>T2 [s]</th><th>±2σ [%], an upper bound</th>"
            "<th>true T2 [s]</th><th>error [%]</th><th>innovation test</th><th>given shaft</th></tr>"]
    for name, estimate in estimates.items():
        std = estimate.get("T2_std")
        band = "—" if std is None else f"{200 * std / estimate['T2']:.1f}"
        truth = estimate.get("true_T2")
        true_cell = "—" if truth is None else f"{truth:.4g}"
        error_cell = "—" if truth is None else f"{estimate['error_percent']:+.2f}"
        test = innovations.get(name)
        fit = "—" if test is None else (
            f"{'fits' if test['consistent'] else 'does NOT fit'} (worst NIS {test['nis_worst_window']:.2f} / "
            f"{test['nis_bound']:.2f}, ρ₁ {test['lag1_correlation']:+.2f} / {test['correlation_bound']:.2f})")
        rows.append(f"<tr><td>{html.escape(name)}</td><td>{estimate['T2']:.4g}</td><td>{band}</td>"
                    f"<td>{true_cell}</td><td>{error_cell}</td><td>{fit}</td>"
                    f"<td>{html.escape(_shaft_check(estimate))}</td></tr>")
    rows.append("</table>")
    return rows + _shaft(identification.get("Tc") or {}) + _motor(identification.get("T1") or {})


def _shaft_check(estimate: dict) -> str:
    """What the shaft check found (``cosim.run.trust``): each copy's Tc, how far its
    log-likelihood ended behind the given shaft's and its T2; "—" where the run did not ask."""
    check = estimate.get("shaft_check")
    if check is None:
        return "—" if "given_Tc" not in estimate else f"Tc {estimate['given_Tc']:.4g} s, not checked"
    copies = "; ".join(f"on {c['Tc']:.4g} s " + ("diverged" if c["T2"] is None else f"T2 {c['T2']:.4g} s")
                       + f", log-likelihood {abs(c['behind']):.1f} {'behind' if c['behind'] >= 0 else 'ahead'} ("
                       + ("ruled out" if c["ruled_out"] else "NOT ruled out") + ")"
                       for c in check["copies"])
    return f"Tc {check['Tc']:.4g} s given; {copies}"


def _shaft(estimates: dict) -> list[str]:
    """The table of the shaft's Tc, for the estimators that identify it (``identify: [T2, Tc]``)."""
    return _parameter_table(estimates, "Tc", ("stiffness [N·m/rad]", "stiffness_N_m_per_rad"))


def _motor(estimates: dict) -> list[str]:
    """The table of the motor's T1, for the estimators that identify it (``identify: [T1, T2]``)."""
    return _parameter_table(estimates, "T1", ("motor inertia [kg·m²]", "J_motor_kg_m2"))


def _parameter_table(estimates: dict, key: str, si: tuple[str, str]) -> list[str]:
    """An identified parameter's table: its final value, its band, its value in SI units (where
    the plant has a base), the truth and the error."""
    if not estimates:
        return []
    rows = [f"<table><tr><th>estimator</th><th>{key} [s]</th><th>±2σ [%]</th><th>{si[0]}</th>"
            f"<th>true {key} [s]</th><th>error [%]</th></tr>"]
    for name, estimate in estimates.items():
        value, std, truth = estimate[key], estimate.get(f"{key}_std"), estimate.get(f"true_{key}")
        converted = estimate.get(si[1])
        cells = [f"{value:.4g}", "—" if std is None else f"{200 * std / value:.1f}",
                 "—" if converted is None else f"{converted:.4g}", "—" if truth is None else f"{truth:.4g}",
                 "—" if truth is None else f"{estimate['error_percent']:+.2f}"]
        rows.append(f"<tr><td>{html.escape(name)}</td>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    rows.append("</table>")
    return rows


def _metrics(metrics: dict) -> list[str]:
    absolute, relative = metrics.get("absolute") or {}, metrics.get("relative") or {}
    if not absolute:
        return []
    variables = metrics_module.VARIABLES
    head = "".join(f"<th>Δ{v}</th>" for v in variables)
    rows = ["<h2>Errors (Eq. 15: mean absolute, T2 in T2N)</h2>", f"<table><tr><th></th>{head}</tr>"]
    for label, errors in absolute.items():
        rows.append(f"<tr><td>{html.escape(label)}</td>"
                    + "".join(f"<td>{_cell(errors[v], '.3e')}</td>" for v in variables)
                    + "</tr>")
    rows.append("</table>")
    if relative:
        rows.append(f"<p>Eq. (16): relative to {html.escape(str(metrics.get('reference')))} [%]</p><table><tr><th></th>"
                    + "".join(f"<th>δ{v}</th>" for v in variables) + "</tr>")
        for label, errors in relative.items():
            rows.append(f"<tr><td>{html.escape(label)}</td>"
                        + "".join(f"<td>{_cell(errors[v], '.2f')}</td>" for v in variables)
                        + "</tr>")
        rows.append("</table>")
    return rows


def _cell(value, spec: str) -> str:
    return "—" if value is None else format(value, spec)


def _versions(versions: dict) -> str:
    return "written by cosim; " + ", ".join(f"{k} {v}" for k, v in versions.items())
