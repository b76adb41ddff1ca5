"""A run imports only what it uses: the plotting, MAT and Parquet libraries load when a
run draws figures or writes those formats, tqdm when a bar is drawn on a terminal, not when
`cosim.run` is imported."""

from __future__ import annotations

import json
import subprocess
import sys


def test_importing_cosim_run_loads_no_plotting_mat_or_parquet_library():
    code = ("import json, sys; import cosim.run; "
            "print(json.dumps([m for m in ('matplotlib', 'scipy.io', 'pyarrow', 'tqdm') if m in sys.modules]))")
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout) == []
