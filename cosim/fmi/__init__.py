"""The plant side of a run: FMUs opened through fmpy, and recordings replayed in their place."""

from .recording import ROLES, Recording
from .runtime import FmuRuntime, ModelExchangeRuntime, PlantError, SolverSettings, open_fmu
from .variables import FmuVariable

__all__ = ["FmuRuntime", "FmuVariable", "ModelExchangeRuntime", "PlantError", "ROLES", "Recording", "SolverSettings",
           "open_fmu"]
