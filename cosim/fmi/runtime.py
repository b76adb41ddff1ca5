"""Opening an FMU for a run: :func:`open_fmu` gives its Co-Simulation interface
(:class:`~cosim.fmi.cosimulation.FmuRuntime`) or its Model Exchange interface integrated by
fmpy's solvers (:class:`~cosim.fmi.model_exchange.ModelExchangeRuntime`).

The rooms, as fmpy splits its own: the FMU file (description, binary, interfaces, errors)
in :mod:`cosim.fmi.fmu_file`, the log messages in :mod:`cosim.fmi.fmu_logging`, one module
per interface. The names below are re-exported for the rest of the project.
"""

from __future__ import annotations

from pathlib import Path

from .cosimulation import FmuRuntime
from .fmu_file import InterfaceError, PlantError, chosen_interface, interface_problem, probe_binary, read_description
from .model_exchange import ModelExchangeRuntime, SolverSettings


def open_fmu(path: Path, instance_name: str = "plant", interface: str = "auto", solver=None) -> "FmuRuntime":
    """The FMU at ``path`` as a runtime: its Co-Simulation interface, or its Model Exchange
    interface integrated by fmpy's solvers (:class:`ModelExchangeRuntime`). ``auto`` takes
    Co-Simulation where the FMU has it, else Model Exchange."""
    path = Path(path)
    description = read_description(path)
    problem = interface_problem(description, interface, path.name)
    if problem:
        raise InterfaceError(problem)
    if chosen_interface(description, interface) == "model-exchange":
        return ModelExchangeRuntime(path, instance_name, solver or SolverSettings(), description)
    return FmuRuntime(path, instance_name, description)


__all__ = ["FmuRuntime", "InterfaceError", "ModelExchangeRuntime", "PlantError", "SolverSettings", "chosen_interface",
           "interface_problem", "open_fmu", "probe_binary", "read_description"]
