"""Modelica -> FMI 2.0 Co-Simulation FMU exporter (rumoca + sympy + a shared C framework)."""

from .build import BuildOptions, build_fmu, generate_sources, recompile_fmu
from .errors import ModelError

__all__ = ["BuildOptions", "ModelError", "build_fmu", "generate_sources", "recompile_fmu"]
