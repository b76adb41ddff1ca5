"""Helpers for scenario tests: a small valid scenario written next to the project's FMU."""

from __future__ import annotations

import functools
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from conftest import FMU


def base_scenario(**changes) -> dict:
    scenario = {
        "name": "small",
        "T2N": 0.203,
        "step": 0.005,
        "duration": 1.0,
        "plant": {"fmu": str(FMU), "parameters": {"T2": "3 T2N"}},
        "signals": {
            "speed_reference": {"type": "reversal", "amplitude": 1.0, "period": 1.0, "start": 0.05, "ramp_time": 0.2},
            "load_torque": {"type": "steps", "steps": [[0.3, 0.5]]},
        },
        "noise": {"seed": 3, "std": {"w1": 0.002}},
        "estimators": [
            {"name": "MNEKF", "type": "MNEKF", "initial_T2": ["6.5 T2N", "0.5 T2N"], "filter": {"discretisation": "zoh"}},
            {"name": "NEKF", "type": "NEKF", "initial_T2": "0.5 T2N"},
        ],
        "outputs": {"figures": False, "formats": ["csv"]},
    }
    scenario.update(changes)
    return scenario


def write(path: Path, scenario: dict | str) -> Path:
    path.write_text(scenario if isinstance(scenario, str) else yaml.safe_dump(scenario, sort_keys=False))
    return path


# The libraries a command imports, loaded once into the fork server every ``cosim`` of a test
# process is forked from: a command then starts in milliseconds instead of an interpreter's
# second, in a process of its own as from the shell (its exit status, streams, folder and
# environment). Tests of what a fresh interpreter does (its imports, its terminal's encoding,
# a module hidden from it) start one with subprocess instead.
PRELOADED = ["command_child", "numpy", "scipy.linalg", "pandas", "yaml", "pydantic", "fmpy", "estimators",
             "cosim.cli", "cosim.scenario", "cosim.run"]


@functools.cache
def _fresh_path() -> list[str]:
    """``sys.path`` of an interpreter started here, but for its first entry (the script's folder)."""
    listed = subprocess.run([sys.executable, "-c", "import json, sys; print(json.dumps(sys.path[1:]))"],
                            capture_output=True, text=True, check=True, cwd="/")
    return json.loads(listed.stdout)


@functools.cache
def _fork_server():
    """The multiprocessing context whose server (started at its first child) has PRELOADED."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(PRELOADED)
    return context


def cosim(*args, cwd=None) -> subprocess.CompletedProcess:
    """``cosim ARGS`` as a user types it, in a process of its own: its exit status and output."""
    import command_child

    argv = [str(a) for a in args]
    context = _fork_server()
    with tempfile.TemporaryDirectory(prefix="cosim-command-") as folder:
        out, err, status = Path(folder) / "stdout", Path(folder) / "stderr", Path(folder) / "status"
        out.touch()
        err.touch()
        folder_of_command = os.path.abspath(cwd or os.getcwd())
        child = context.Process(target=command_child.run, args=(argv, folder_of_command, _fresh_path(),
                                                                dict(os.environ), str(out), str(err), str(status)))
        child.start()
        child.join()
        # the child's own record of its status; the process's exit code where it died before
        # writing one (a signal)
        returncode = int(status.read_text()) if status.exists() else child.exitcode
        return subprocess.CompletedProcess(["cosim", *argv], returncode, out.read_text(errors="replace"),
                                           err.read_text(errors="replace"))