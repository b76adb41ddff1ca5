"""What an FMU offers, read from its model description: the `cosim info FMU` command.

Everything a scenario maps comes from here: each variable's name, causality,
variability, type, unit (its own or its declared type's) and start value, array
dimensions (FMI 3.0), the interfaces (Co-Simulation, Model Exchange) with their model
identifiers, the platforms the archive has binaries for and the default experiment.
"""

from __future__ import annotations

from pathlib import Path

from .runtime import PlantError


def fmu_summary(path: Path) -> str:
    """The text of ``cosim info``; an unreadable file is a PlantError naming it."""
    import fmpy
    from fmpy import read_model_description

    path = Path(path)
    if not path.is_file():
        raise PlantError(f"{path}: no such FMU file")
    try:
        description = read_model_description(str(path))
        platforms = fmpy.supported_platforms(str(path))
    except Exception as exc:  # fmpy raises plain exceptions for broken archives
        raise PlantError(f"{path}: not a readable FMU ({exc})") from None
    interfaces = [f"{label} ({element.modelIdentifier})" for label, element in
                  (("Co-Simulation", description.coSimulation), ("Model Exchange", description.modelExchange))
                  if element is not None]
    experiment = description.defaultExperiment
    lines = [
        f"{path.name}: {description.modelName}",
        f"  FMI version      {description.fmiVersion}",
        f"  interfaces       {', '.join(interfaces) or '(none)'}",
        f"  platforms        {', '.join(p for p in platforms if p != 'c-code') or '(no binaries)'}"
        + (" + C sources" if "c-code" in platforms else ""),
        f"  generation tool  {description.generationTool or '(not stated)'}",
    ]
    if experiment is not None:
        parts = [f"{name} {value}" for name, value in (("start", experiment.startTime), ("stop", experiment.stopTime),
                                                       ("step", experiment.stepSize), ("tolerance", experiment.tolerance))
                 if value is not None]
        lines.append(f"  experiment       {', '.join(parts) or '(empty)'} (the default experiment)")
    rows = [("name", "causality", "variability", "type", "unit", "start")]
    names = {v.valueReference: v.name for v in description.modelVariables}
    for v in description.modelVariables:
        unit = v.unit or (getattr(v.declaredType, "unit", None) if v.declaredType is not None else None)
        kind = v.type + (f"[{','.join(_dimension(d, names) for d in v.dimensions)}]" if v.dimensions else "")
        rows.append((v.name, v.causality or "local", v.variability or "continuous", kind, unit or "-",
                     "-" if v.start in (None, "") else str(v.start)))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]) - 1)]
    lines.append(f"  variables ({len(rows) - 1}):")
    for row in rows:
        lines.append("    " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)) + "  " + row[-1])
    return "\n".join(lines)


def _dimension(dimension, names: dict) -> str:
    """A fixed size, or the structural parameter that sets it."""
    if dimension.start is not None:
        return str(dimension.start)
    return names.get(dimension.valueReference, f"vr {dimension.valueReference}")
