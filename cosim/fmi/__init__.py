"""The plant side of a run: FMUs opened through fmpy, and recordings replayed in their place."""

from .recording import ROLES, Recording
from .runtime import FmuRuntime, FmuVariable, PlantError

__all__ = ["FmuRuntime", "FmuVariable", "PlantError", "ROLES", "Recording"]
