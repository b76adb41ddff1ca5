"""A run imports only what it uses: the plotting, MAT and Parquet libraries load when a
run draws figures or writes those formats, tqdm when a bar is drawn on a terminal, not when
`cosim.run` is imported."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run


def test_importing_cosim_run_loads_no_plotting_mat_or_parquet_library():
    code = ("import json, sys; import cosim.run; from cosim.run import run_scenario, Simulation, RunResult; "
            "print(json.dumps([m for m in ('matplotlib', 'scipy.io', 'pyarrow', 'tqdm') if m in sys.modules]))")
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout) == []


def test_a_run_imports_matplotlib_and_scipy_io_only_for_figures_and_mat_files(tmp_path):
    """A CSV-only run without figures loads neither, nor a C parser (the declarations of the
    FMI calls the loop makes through cffi are prepared at install); the figure process of
    the command line imports matplotlib in its own interpreter, never in the run's."""
    from conftest import ROOT

    scenario = str(ROOT / "scenarios" / "test1.yaml")
    code = (f"import json, sys; from cosim.run import run_scenario; run_scenario({scenario!r}, ['duration=0.5', "
            f"'outputs.formats=[csv]'], out={str(tmp_path / 'csv')!r}, figures=False, progress=False); "
            "print(json.dumps([m for m in ('matplotlib', 'scipy.io', 'pyarrow', 'pycparser') if m in sys.modules]))")
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout) == []
    code = ("import json, sys; from cosim.cli import main; "
            f"main(['run', {scenario!r}, '--set', 'duration=0.5', '--out', {str(tmp_path / 'cli')!r}]); "
            "print(json.dumps([m for m in ('matplotlib',) if m in sys.modules]))")
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout.splitlines()[-1]) == []
    assert (tmp_path / "cli" / "figures" / "figure3.png").exists()
