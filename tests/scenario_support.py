"""Helpers for scenario tests: a small valid scenario written next to the project's FMU."""

from __future__ import annotations

import subprocess
import sys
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


def cosim(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd)
