"""Write ``modelDescription.xml`` (FMI 2.0 Co-Simulation) and ``buildDescription.xml``."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from .codegen import ScalarVariable, c_double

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


def model_description_xml(
    *,
    model_name: str,
    identifier: str,
    guid: str,
    description: str,
    generation_tool: str,
    layout: list[ScalarVariable],
    experiment: dict[str, float],
    source_file: str,
    variable_step: bool = True,
    dependencies: dict[str, list[str]] | None = None,
    interfaces: tuple[str, ...] = ("cs",),
) -> str:
    """The XML text of ``modelDescription.xml``.

    Its keyword-only arguments are the attributes of the one document written, and its
    body follows the document's element order (model attributes, co-simulation, log
    categories, experiment, variables, model structure), hence its length.
    """
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": model_name,
            "guid": guid,
            "description": description,
            "generationTool": generation_tool,
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    common = {"modelIdentifier": identifier, "needsExecutionTool": "false"}
    capabilities = {"canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
                    "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                    "providesDirectionalDerivative": "false"}
    elements = []
    if "me" in interfaces:  # the schema's order: ModelExchange before CoSimulation
        elements.append(ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true",
                                                              **capabilities}))
    if "cs" in interfaces:
        elements.append(ET.SubElement(root, "CoSimulation", {
            **common,
            "canHandleVariableCommunicationStepSize": "true" if variable_step else "false",
            "canInterpolateInputs": "false",
            "canRunAsynchronuously": "false",
            **capabilities,
        }))
    for element in elements:
        files = ET.SubElement(element, "SourceFiles")
        ET.SubElement(files, "File", {"name": source_file})

    units = sorted({v.unit for v in layout if v.unit})
    if units:
        definitions = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            element = ET.SubElement(definitions, "Unit", {"name": unit})
            if unit in _BASE_UNITS:
                ET.SubElement(element, "BaseUnit", _BASE_UNITS[unit])

    categories = ET.SubElement(root, "LogCategories")
    for name, text in (
        ("logStatusError", "Refused calls and failed steps (always logged)"),
        ("logStatusWarning", "Warnings"),
        ("logAll", "Everything"),
    ):
        ET.SubElement(categories, "Category", {"name": name, "description": text})

    default = {"startTime": c_double(experiment.get("StartTime", 0.0))}
    if "StopTime" in experiment:
        default["stopTime"] = c_double(experiment["StopTime"])
    default["stepSize"] = c_double(experiment.get("Interval", 0.005))
    ET.SubElement(root, "DefaultExperiment", default)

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

    structure = ET.SubElement(root, "ModelStructure")
    index = {v.vr: i + 1 for i, v in enumerate(layout)}
    position = {v.name: i + 1 for i, v in enumerate(layout)}

    def unknown(element, v) -> None:
        attributes = {"index": str(index[v.vr])}
        if dependencies is not None and v.name in dependencies:
            attributes["dependencies"] = " ".join(str(position[n]) for n in dependencies[v.name])
        ET.SubElement(element, "Unknown", attributes)

    outputs = [v for v in layout if v.causality == "output"]
    derivatives = [v for v in layout if v.kind == "derivative"]
    if outputs:
        element = ET.SubElement(structure, "Outputs")
        for v in outputs:
            unknown(element, v)
    if derivatives:
        element = ET.SubElement(structure, "Derivatives")
        for v in derivatives:
            unknown(element, v)
    initial = [v for v in layout if v.kind in ("output", "derivative", "calculated")]
    if initial:
        element = ET.SubElement(structure, "InitialUnknowns")
        for v in sorted(initial, key=lambda v: index[v.vr]):
            ET.SubElement(element, "Unknown", {"index": str(index[v.vr])})
    return _indent(root)


def build_description_xml(identifier: str, source_file: str) -> str:
    """The FMI 3.0 ``sources/buildDescription.xml``, for importers that read it."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    configuration = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": identifier})
    files = ET.SubElement(configuration, "SourceFileSet", {"language": "C99"})
    ET.SubElement(files, "SourceFile", {"name": source_file})
    return _indent(root)
