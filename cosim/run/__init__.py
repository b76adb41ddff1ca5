"""A run: the plan, the stepping loop, signals, recorder, output writer, metrics and plots.

``run_scenario(path)`` loads a scenario, builds its estimators and its plan, steps it
and writes the results folder (:mod:`cosim.run.outputs`).

The names below load on first use: importing a module of this package (the figure
process imports :mod:`cosim.run.plots`) does not import the scenario schema and the
whole run with it.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "run_scenario": "runner", "run_loaded": "runner", "results_folder": "runner",
    "Simulation": "loop", "Stop": "loop", "RunResult": "outputs", "ResultsFolderError": "folder",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_WHERE])
