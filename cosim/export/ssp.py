"""The coupled system as an SSP 1.0 archive: ``cosim export-ssp SCENARIO -o OUT.ssp``.

The archive holds ``SystemStructure.ssd`` and, under ``resources/``, the scenario's FMUs
(the plant and its components) and the estimator FMU exported from it. The connections
are the scenario's bus links between FMUs (with their scales and offsets as linear
transformations) and the estimator's inputs ``me`` and ``w1``; the parameter values
are the scenario's; the default experiment runs the scenario's duration with the step
``Ts`` and carries the OSP annotation of a fixed-step algorithm, which libcosim needs.

What an SSP cannot say is refused or left out, and said: the scenario's signals become
start values of the inputs they feed, so they must be constant (a time-varying reference
needs a signal source the importing tool provides); measurement noise is not part of the
system (the estimator sees the plant's w1). FMI masters that read SSPs (OSP libcosim, Vico
ecos) step all FMUs on the values of the previous communication point (Jacobi), so a
connection delays by one step.
"""

from __future__ import annotations

import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from ..compiler.variables import c_double
from .estimator_fmu import ExportError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for prefix, uri in NS.items():
    ET.register_namespace(prefix, uri)


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


class _System:
    """The elements, parameter values and connections being collected."""

    def __init__(self):
        self.components: dict[str, dict] = {}  # name -> {"source", "parameters", "connectors"}
        self.connections: list[tuple] = []

    def component(self, name: str, source: str, parameters: dict) -> None:
        self.components[name] = {"source": source, "parameters": dict(parameters), "connectors": {}}

    def connect(self, start: tuple[str, str], end: tuple[str, str], factor: float = 1.0, offset: float = 0.0) -> None:
        self.components[start[0]]["connectors"][start[1]] = "output"
        self.components[end[0]]["connectors"][end[1]] = "input"
        self.connections.append((start, end, factor, offset))


def _producers(scenario) -> dict[str, tuple[str, str, float, float]]:
    """bus name -> (FMU instance, its output variable, scale, offset) for every FMU output."""
    out = {}
    fmus = [(scenario.plant.instance_name, scenario.plant)] + [(c.name, c) for c in scenario.components]
    for name, spec in fmus:
        for bus_name, mapping in spec.outputs.items():
            out.setdefault(bus_name, (name, mapping.source, mapping.scale, mapping.offset))
    return out


def _source(scenario, producers, bus_name: str, where: str):
    """A bus name as ``("fmu", (instance, variable, scale, offset))`` or ``("value", v)``."""
    if bus_name in producers:
        return "fmu", producers[bus_name]
    signal = scenario.signals.get(bus_name)
    if signal is not None and signal.type == "constant":
        return "value", signal.value
    if signal is not None:
        raise ExportError(f"{where}: signal {bus_name!r} is of type {signal.type}; an SSP has no signal sources, "
                          "so only constant signals are exported (as start values)")
    raise ExportError(f"{where}: {bus_name!r} is neither an FMU output nor a constant signal")


def build_system(scenario, base: Path, estimator_fmu: Path, estimator_name: str) -> tuple[_System, dict[str, Path]]:
    if scenario.plant.kind != "fmu":
        raise ExportError("the plant is a recording: an SSP couples FMUs")
    if scenario.connections:
        raise ExportError("estimates fed back to FMUs (connections) are not exported yet")
    system, files = _System(), {}
    producers = _producers(scenario)
    fmus = [(scenario.plant.instance_name, scenario.plant)] + [(c.name, c) for c in scenario.components]
    for name, spec in fmus:
        path = (base / spec.fmu).resolve()
        files[f"resources/{path.name}"] = path
        system.component(name, f"resources/{path.name}", {**spec.start, **spec.parameters})
    files[f"resources/{estimator_fmu.name}"] = estimator_fmu
    system.component(estimator_name, f"resources/{estimator_fmu.name}", {})
    for name, spec in fmus:
        for variable, mapping in spec.inputs.items():
            kind, source = _source(scenario, producers, mapping.source, f"{name}.inputs.{variable}")
            if kind == "value":
                system.components[name]["parameters"][variable] = mapping.scale * source + mapping.offset
            else:
                producer, output, scale, offset = source
                system.connect((producer, output), (name, variable), mapping.scale * scale,
                               mapping.scale * offset + mapping.offset)
    spec = next(s for s in scenario.estimators if s.name == estimator_name)
    for bus_name, variable in ((spec.inputs.u, "me"), (spec.inputs.y, "w1")):
        kind, source = _source(scenario, producers, bus_name, f"estimator {estimator_name} input {variable}")
        if kind == "value":
            system.components[estimator_name]["parameters"][variable] = source
        else:
            producer, output, scale, offset = source
            system.connect((producer, output), (estimator_name, variable), scale, offset)
    return system, files


def ssd_xml(scenario, system: _System) -> str:
    from .. import __version__

    root = ET.Element(_q("ssd:SystemStructureDescription"),
                      {"version": "1.0", "name": scenario.name, "generationTool": f"mnekf-cosim {__version__} (cosim export-ssp)"})
    top = ET.SubElement(root, _q("ssd:System"), {"name": scenario.name})
    elements = ET.SubElement(top, _q("ssd:Elements"))
    for name, component in system.components.items():
        element = ET.SubElement(elements, _q("ssd:Component"), {"name": name, "source": component["source"],
                                                                "type": "application/x-fmu-sharedlibrary"})
        if component["connectors"]:
            connectors = ET.SubElement(element, _q("ssd:Connectors"))
            for connector, kind in component["connectors"].items():
                c = ET.SubElement(connectors, _q("ssd:Connector"), {"name": connector, "kind": kind})
                ET.SubElement(c, _q("ssc:Real"))
        if component["parameters"]:
            bindings = ET.SubElement(element, _q("ssd:ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd:ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd:ParameterValues"))
            parameter_set = ET.SubElement(values, _q("ssv:ParameterSet"), {"version": "1.0", "name": "scenario"})
            parameters = ET.SubElement(parameter_set, _q("ssv:Parameters"))
            for parameter, value in component["parameters"].items():
                p = ET.SubElement(parameters, _q("ssv:Parameter"), {"name": parameter})
                ET.SubElement(p, _q("ssv:Real"), {"value": c_double(float(value))})
    connections = ET.SubElement(top, _q("ssd:Connections"))
    for (start, end, factor, offset) in system.connections:
        connection = ET.SubElement(connections, _q("ssd:Connection"), {
            "startElement": start[0], "startConnector": start[1], "endElement": end[0], "endConnector": end[1]})
        if factor != 1.0 or offset != 0.0:
            ET.SubElement(connection, _q("ssc:LinearTransformation"),
                          {"factor": c_double(factor), "offset": c_double(offset)})
    experiment = ET.SubElement(root, _q("ssd:DefaultExperiment"),
                               {"startTime": "0.0", "stopTime": c_double(scenario.duration)})
    annotations = ET.SubElement(experiment, _q("ssd:Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc:Annotation"), {"type": "com.opensimulationplatform"})
    algorithm = ET.SubElement(annotation, _q("osp:Algorithm"))
    ET.SubElement(algorithm, _q("osp:FixedStepAlgorithm"), {"baseStepSize": c_double(scenario.step)})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def export_ssp(scenario, document, estimator_name: str | None, kind: str, output: Path) -> Path:
    """Write the scenario's system (its FMUs and its estimator as an FMU of ``kind``) as an SSP."""
    from . import export_estimator, scenario_estimator

    spec = scenario_estimator(scenario, estimator_name)
    base = Path(document.file).resolve().parent
    output = Path(output)
    with tempfile.TemporaryDirectory() as work:
        estimator_fmu = export_estimator(scenario, spec.name, kind, Path(work) / f"{spec.name}.fmu")
        system, files = build_system(scenario, base, estimator_fmu, spec.name)
        output.parent.mkdir(parents=True, exist_ok=True)
        temporary = output.with_suffix(output.suffix + ".part")
        with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("SystemStructure.ssd", ssd_xml(scenario, system))
            for name, path in sorted(files.items()):
                archive.write(path, name)
        shutil.move(temporary, output)
    return output
