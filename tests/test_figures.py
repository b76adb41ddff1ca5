"""Figures 3 and 4 show what the estimates settle to, not the start-up transient."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROOT
from cosim.run import run_scenario
from cosim.run.plots import SETTLING_MIN_S, draw_figure3, draw_figure4

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("figures")


@pytest.fixture(scope="module")
def test4(tmp_path_factory):
    """Test 4: members started at 6.5, 0.5 and 3.5 T2N swing up to ~100 T2N in the first 0.1 s."""
    return run_scenario(ROOT / "scenarios" / "test4.yaml", out=tmp_path_factory.mktemp("t4") / "out", figures=False)


def visible(ax, time: np.ndarray, curve: np.ndarray) -> float:
    """The part of the axis height the settled curve spans (after the transient); 0 when it
    leaves the axis."""
    low, high = ax.get_ylim()
    settled = curve[time >= time[0] + SETTLING_MIN_S]
    if settled.min() < low or settled.max() > high:
        return 0.0
    return float((settled.max() - settled.min()) / (high - low))


def test_figure4_shows_the_convergence_and_the_truth(test4):
    columns, T2N = test4.columns, test4.scenario.T2N
    assert np.nanmax(columns["MNEKF.NEKF3.T2"]) / T2N > 20  # the transient the old axis was stretched by
    labels = ["MNEKF", "MNEKF.NEKF1", "MNEKF.NEKF2", "MNEKF.NEKF3"]
    fig = draw_figure4([(label, columns["time"], columns[f"{label}.T2"]) for label in labels],
                       (columns["time"], columns["T2"]), T2N, fused="MNEKF")
    ax = fig.axes[0]
    low, high = ax.get_ylim()
    assert low < 2.0 < high  # the truth, 2 T2N, on the axis
    assert any(line.get_label() == "true" for line in ax.get_lines())
    # the settled curves fill a visible part of the axis: with limits from all the data the
    # fused curve's settling (1.83 .. 2.05 T2N) was 0.2 % of a 0 .. 100 axis
    assert visible(ax, columns["time"], columns["MNEKF.T2"] / T2N) > 0.2
    spans = [visible(ax, columns["time"], columns[f"{label}.T2"] / T2N) for label in labels]
    assert min(spans) > 0 and max(spans) > 0.5


def test_figure3s_panels_show_the_settled_estimates(test4):
    columns, T2N = test4.columns, test4.scenario.T2N
    fig = draw_figure3(columns, "MNEKF", ["MNEKF.NEKF1", "MNEKF.NEKF2", "MNEKF.NEKF3"], T2N)
    axes = fig.axes[:5]
    time = columns["time"]
    assert visible(axes[4], time, columns["MNEKF.T2"] / T2N) > 0.2  # the T2 panel
    for ax, variable in zip(axes[:4], ("w1", "w2", "ms", "mL")):
        assert visible(ax, time, columns[variable]) > 0.5, variable


def test_the_command_draws_in_a_second_process_the_same_figures_as_a_run_in_process(tmp_path):
    """`cosim run` draws in a second process (started at once, matplotlib imported while the
    FMUs step); the files are those of a run drawing in its own process, byte for byte."""
    import subprocess
    import sys

    overrides = ["duration=2.0"]
    run_scenario(ROOT / "scenarios" / "test4.yaml", overrides, out=tmp_path / "here")
    completed = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(ROOT / "scenarios" / "test4.yaml"),
                                "--set", *overrides, "--out", str(tmp_path / "there")], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    here, there = (sorted((tmp_path / side / "figures").iterdir()) for side in ("here", "there"))
    assert [p.name for p in here] == [p.name for p in there] == ["figure3.png", "figure4.png"]
    for a, b in zip(here, there):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_figures_that_cannot_be_drawn_are_a_warning_of_a_run_that_keeps_its_results(tmp_path):
    """matplotlib hidden from the figure process: the time series and metrics are written, the
    run says in one line that its figures are missing and why."""
    import json
    import os
    import subprocess
    import sys

    hidden = tmp_path / "hide" / "matplotlib"
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text("raise ImportError('matplotlib hidden by the test')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path / "hide"), str(ROOT)]))
    completed = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(ROOT / "scenarios" / "test4.yaml"),
                                "--set", "duration=1.0", "--out", str(tmp_path / "out")], capture_output=True, text=True,
                               env=env, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert "warning: the figures could not be drawn: " in completed.stderr
    assert "matplotlib hidden by the test" in completed.stderr
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    assert status["complete"] and status["figures"] == []
    assert any("figures could not be drawn" in p for p in status["problems"])
    assert (tmp_path / "out" / "timeseries.csv").exists() and (tmp_path / "out" / "metrics.json").exists()


def test_detected_and_followed_changes_are_marked_on_the_T2_axes(test4):
    """A detected change is a dotted line, a small change followed (``cosim.run.trust``) a
    dash-dotted one, each named once in the legend of the axes that draw them."""
    columns, T2N = test4.columns, test4.scenario.T2N
    members = ["MNEKF.NEKF1", "MNEKF.NEKF2", "MNEKF.NEKF3"]
    figures = {"figure 3": (draw_figure3(columns, "MNEKF", members, T2N, changes=[2.0, 3.0], followed=[5.0]), 4),
               "figure 4": (draw_figure4([("MNEKF", columns["time"], columns["MNEKF.T2"])], None, T2N,
                                         fused="MNEKF", changes=[2.0, 3.0], followed=[5.0]), 0)}
    for name, (fig, panel) in figures.items():
        ax = fig.axes[panel]
        marks = {(line.get_linestyle(), float(line.get_xdata()[0])) for line in ax.get_lines()
                 if len(set(line.get_xdata())) == 1}
        assert marks == {(":", 2.0), (":", 3.0), ("-.", 5.0)}, name
        legend = [text.get_text() for text in ax.get_legend().get_texts()]
        assert legend.count("change detected") == 1 and legend.count("small change followed") == 1, name
