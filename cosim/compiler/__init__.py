"""Modelica -> FMI 2.0 Co-Simulation FMU exporter (rumoca + sympy + a shared C framework).

The exporter's names load on first use, so that packaging an FMU (:mod:`.packaging`) or
describing its variables (:mod:`.variables`) needs neither rumoca nor sympy.
"""

from .errors import ModelError

__all__ = ["BuildOptions", "ModelError", "build_fmu", "generate_sources", "recompile_fmu"]


def __getattr__(name: str):
    if name in ("BuildOptions", "build_fmu", "generate_sources", "recompile_fmu"):
        from . import build

        return getattr(build, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
