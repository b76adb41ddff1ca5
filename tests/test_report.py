"""``report.html``: one self-contained page per run, rendered by a real browser (Debian's
headless Chromium, which .ci/run installs)."""

from __future__ import annotations

import html
import re
import shutil
import subprocess

import numpy as np
import pytest
from matplotlib.image import imread

from conftest import ROOT
from cosim.run import run_scenario
import synthetic
from synthetic import T2N, TC

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def screenshot(page, png, tmp_path):
    """The page rendered by headless Chromium (flags as the workplace's closed network needs)."""
    if not CHROMIUM:
        pytest.skip("rendering the report needs Chromium: apt-get install chromium (as .ci/run does)")
    completed = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                                "--no-first-run", "--disable-background-networking", "--disable-component-update",
                                "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1200,1600",
                                f"--screenshot={png}", page.as_uri()], capture_output=True, text=True, timeout=120)
    assert png.is_file(), completed.stderr
    return imread(png)[..., :3]


def test_the_report_holds_the_verdict_the_band_and_the_figures_and_renders(tmp_path):
    result = run_scenario(ROOT / "scenarios" / "identify_recording.yaml", out=tmp_path / "run")
    page = tmp_path / "run" / "report.html"
    text = page.read_text()
    assert result.identified[0] in text  # "MNEKF: T2 = ... s ± ... % (2σ, an upper bound); true ..."
    assert re.search(r"± \d+\.\d % \(2σ, an upper bound\)", text)
    assert text.count('src="data:image/png;base64,') == 2  # figures 3 and 4, embedded
    # self-contained: nothing fetched from elsewhere
    assert not re.search(r"""(src|href)=["'](https?:|//)""", text) and "<script" not in text and "<link" not in text
    assert "<details><summary>scenario.resolved.yaml</summary>" in text
    image = screenshot(page, tmp_path / "page.png", tmp_path)
    ink = (image.mean(axis=2) < 0.6).mean()
    assert ink > 0.02, ink  # text, tables and plots, not a blank page
    green = np.all(np.abs(image - np.array([0xe6, 0xf4, 0xea]) / 255) < 0.02, axis=2).mean()
    assert green > 0.002, green  # the verdict box of a trusted run is drawn


def test_an_untrusted_run_says_so_at_the_top(tmp_path):
    log = tmp_path / "log.csv"
    synthetic.bench_log(2 * T2N, 8.0, 1e-3, 5, Tc=0.6 * TC).to_csv(log, index=False)
    result = run_scenario(ROOT / "scenarios" / "identify_recording.yaml", [f"plant.recording={log}"],
                          out=tmp_path / "run", figures=False)
    text = (tmp_path / "run" / "report.html").read_text()
    assert 'class="verdict untrusted"' in text and "Not to be trusted" in text
    assert "does NOT fit" in text
    for problem in result.problems:
        assert html.escape(problem) in text
    assert "data:image/png" not in text  # --no-figures: none embedded
    image = screenshot(tmp_path / "run" / "report.html", tmp_path / "page.png", tmp_path)
    red = np.all(np.abs(image - np.array([0xfc, 0xe8, 0xe6]) / 255) < 0.02, axis=2).mean()
    assert red > 0.002, red
