"""Write ``modelDescription.xml`` (FMI 2.0 Co-Simulation) and ``buildDescription.xml``."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

from .variables import ScalarVariable, c_double

# Base-unit exponents of the units the per-unit drive models use; others are
# declared without a BaseUnit (allowed by FMI 2.0).
_BASE_UNITS = {
    "1": {},
    "s": {"s": "1"},
    "1/s": {"s": "-1"},
    "rad/s": {"rad": "1", "s": "-1"},
    "rad": {"rad": "1"},
    "N.m": {"kg": "1", "m": "2", "s": "-2"},
    "kg.m2": {"kg": "1", "m": "2"},
}


def _indent(element: ET.Element) -> str:
    ET.indent(element, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(element, encoding="unicode") + "\n"


@dataclass(frozen=True)
class FmuDescription:
    """What ``modelDescription.xml`` says of one FMU: who it is (names, GUID, the tool), what
    it holds (its variables, default experiment, output dependencies) and how it is built
    (the source file, its interfaces, whether its step size may vary)."""

    model_name: str
    identifier: str
    guid: str
    description: str
    generation_tool: str
    layout: list[ScalarVariable]
    experiment: dict[str, float]
    source_file: str
    variable_step: bool = True
    dependencies: dict[str, list[str]] | None = None
    interfaces: tuple[str, ...] = ("cs",)


def model_description_xml(fmu: FmuDescription) -> str:
    """The XML text of ``modelDescription.xml``: its elements in the schema's order."""
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": fmu.model_name,
            "guid": fmu.guid,
            "description": fmu.description,
            "generationTool": fmu.generation_tool,
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    _interfaces(root, fmu)
    _unit_definitions(root, fmu.layout)
    _log_categories(root)
    _default_experiment(root, fmu.experiment)
    _model_variables(root, fmu.layout)
    _model_structure(root, fmu.layout, fmu.dependencies)
    return _indent(root)


def _interfaces(root: ET.Element, fmu: FmuDescription) -> None:
    common = {"modelIdentifier": fmu.identifier, "needsExecutionTool": "false"}
    capabilities = {"canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
                    "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                    "providesDirectionalDerivative": "false"}
    elements = []
    if "me" in fmu.interfaces:  # the schema's order: ModelExchange before CoSimulation
        elements.append(ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true",
                                                              **capabilities}))
    if "cs" in fmu.interfaces:
        elements.append(ET.SubElement(root, "CoSimulation", {
            **common,
            "canHandleVariableCommunicationStepSize": "true" if fmu.variable_step else "false",
            "canInterpolateInputs": "false",
            "canRunAsynchronuously": "false",
            **capabilities,
        }))
    for element in elements:
        files = ET.SubElement(element, "SourceFiles")
        ET.SubElement(files, "File", {"name": fmu.source_file})


def _unit_definitions(root: ET.Element, layout: list[ScalarVariable]) -> None:
    units = sorted({v.unit for v in layout if v.unit})
    if units:
        definitions = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            element = ET.SubElement(definitions, "Unit", {"name": unit})
            if unit in _BASE_UNITS:
                ET.SubElement(element, "BaseUnit", _BASE_UNITS[unit])


def _log_categories(root: ET.Element) -> None:
    categories = ET.SubElement(root, "LogCategories")
    for name, text in (
        ("logStatusError", "Refused calls and failed steps (always logged)"),
        ("logStatusWarning", "Warnings"),
        ("logAll", "Everything"),
    ):
        ET.SubElement(categories, "Category", {"name": name, "description": text})


def _default_experiment(root: ET.Element, experiment: dict[str, float]) -> None:
    default = {"startTime": c_double(experiment.get("StartTime", 0.0))}
    if "StopTime" in experiment:
        default["stopTime"] = c_double(experiment["StopTime"])
    default["stepSize"] = c_double(experiment.get("Interval", 0.005))
    ET.SubElement(root, "DefaultExperiment", default)


def _model_variables(root: ET.Element, layout: list[ScalarVariable]) -> None:
    variables = ET.SubElement(root, "ModelVariables")
    for v in layout:
        attributes = {
            "name": v.name,
            "valueReference": str(v.vr),
            "causality": v.causality,
            "variability": v.variability,
        }
        if v.initial is not None:
            attributes["initial"] = v.initial
        if v.description:
            attributes["description"] = v.description
        element = ET.SubElement(variables, "ScalarVariable", attributes)
        real = {}
        if v.unit:
            real["unit"] = v.unit
        if v.min is not None:
            real["min"] = c_double(v.min)
        if v.max is not None:
            real["max"] = c_double(v.max)
        if v.start is not None:
            real["start"] = c_double(v.start)
        if v.state_index is not None:
            real["derivative"] = str(v.state_index)
        ET.SubElement(element, "Real", real)


def _model_structure(root: ET.Element, layout: list[ScalarVariable], dependencies: dict[str, list[str]] | None) -> None:
    """Outputs and derivatives with the (1-based) indices of what they depend on directly,
    and the initial unknowns."""
    structure = ET.SubElement(root, "ModelStructure")
    index = {v.vr: i + 1 for i, v in enumerate(layout)}
    position = {v.name: i + 1 for i, v in enumerate(layout)}

    def unknown(element, v) -> None:
        attributes = {"index": str(index[v.vr])}
        if dependencies is not None and v.name in dependencies:
            attributes["dependencies"] = " ".join(str(position[n]) for n in dependencies[v.name])
        ET.SubElement(element, "Unknown", attributes)

    for tag, members in (("Outputs", [v for v in layout if v.causality == "output"]),
                         ("Derivatives", [v for v in layout if v.kind == "derivative"])):
        if members:
            element = ET.SubElement(structure, tag)
            for v in members:
                unknown(element, v)
    initial = [v for v in layout if v.kind in ("output", "derivative", "calculated")]
    if initial:
        element = ET.SubElement(structure, "InitialUnknowns")
        for v in sorted(initial, key=lambda v: index[v.vr]):
            ET.SubElement(element, "Unknown", {"index": str(index[v.vr])})


def build_description_xml(identifier: str, source_file: str) -> str:
    """The FMI 3.0 ``sources/buildDescription.xml``, for importers that read it."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    configuration = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": identifier})
    files = ET.SubElement(configuration, "SourceFileSet", {"language": "C99"})
    ET.SubElement(files, "SourceFile", {"name": source_file})
    return _indent(root)
