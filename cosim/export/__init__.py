"""Exports of the project to other FMI tools: the estimator as an FMU (native or
Python-driven), and the coupled system as an SSP archive."""

from __future__ import annotations

from pathlib import Path

from .estimator_fmu import EstimatorSettings, ExportError, build_native

KINDS = ("native", "python", "embedded")


def scenario_estimator(scenario, name: str | None):
    """The scenario's estimator spec called ``name`` (default: its first)."""
    if not scenario.estimators:
        raise ExportError("the scenario has no estimator to export")
    if name is None:
        return scenario.estimators[0]
    for spec in scenario.estimators:
        if spec.name == name:
            return spec
    raise ExportError(f"no estimator {name!r}; the scenario has {', '.join(s.name for s in scenario.estimators)}")


def export_estimator(scenario, name: str | None, kind: str, output: Path, precision: str | None = None) -> Path:
    """Write the scenario's estimator as an FMU of ``kind`` (native or python) to ``output``, or
    as C sources for a controller (embedded, in ``precision``) into the folder ``output``."""
    if kind not in KINDS:
        raise ExportError(f"--kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    if (precision is not None) != (kind == "embedded"):
        raise ExportError("--precision: expected with --kind embedded (float or double), and only there"
                          if precision is not None else
                          "--kind embedded: expected --precision float (a single-precision FPU, e.g. Cortex-M4F) or "
                          "--precision double (a double-precision FPU, e.g. Cortex-M7)")
    spec = scenario_estimator(scenario, name)
    if kind == "embedded":
        from .embedded import export_embedded

        return export_embedded(spec, scenario.step, precision, Path(output))
    settings = EstimatorSettings.from_spec(spec, scenario.step)
    identifier = Path(output).stem if Path(output).stem.isidentifier() else spec.name
    if kind == "native":
        return build_native(settings, Path(output), identifier)
    from .python_fmu import build_python

    return build_python(settings, Path(output), identifier)


__all__ = ["EstimatorSettings", "ExportError", "KINDS", "export_estimator", "scenario_estimator"]
