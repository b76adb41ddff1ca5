"""The plant FMU and the native estimator FMU in fmpy's container FMU (``--kind container``).

No Python in the host: the container (fmpy's prebuilt ``container_fmu`` library) loads the
two FMUs from its resources and steps them in order. Its inputs are
the plant's inputs, its parameters the plant's scenario parameters (start values), its
outputs the plant's outputs and the estimator's fused estimate. fmpy's container (0.3.32)
is FMI 3.0; it transfers the connections ``plant.me -> estimator.me`` and ``plant.w1 ->
estimator.w1`` at the end of each step, so during the step from t_k the estimator sees the
plant's outputs of t_k as they were before the host set its inputs of t_k: the same w1 (a
state), but the torque ``me`` of the previous inputs (the drive's controller feeds its
reference through). The scenario's signals, noise, components and events are not part of it
(the host provides the inputs).
"""

from __future__ import annotations

import tempfile
import uuid
from pathlib import Path

from .estimator_fmu import ExportError

FUSED = ("w1", "w2", "ms", "mL", "T2")


def export_container(scenario, document, estimator_name: str | None, output: Path) -> Path:
    import attrs
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown

    from . import export_estimator, scenario_estimator

    if scenario.plant.kind != "fmu" or scenario.components:
        raise ExportError("the container holds one plant FMU and the estimator FMU: no recording, no components")
    spec = scenario_estimator(scenario, estimator_name)
    output = Path(output)
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        estimator_fmu = export_estimator(scenario, spec.name, "native", work / "estimator.fmu")
        plant_fmu = (Path(document.file).resolve().parent / scenario.plant.fmu).resolve()
        plant = Component(name="plant", filename=plant_fmu, modelDescription=read_model_description(str(plant_fmu)))
        estimator = Component(name="estimator", filename=estimator_fmu,
                              modelDescription=read_model_description(str(estimator_fmu)))
        by_name = {c.name: {v.name: v for v in c.modelDescription.modelVariables} for c in (plant, estimator)}
        producers = {bus: m.source for bus, m in scenario.plant.outputs.items()}
        for bus in (spec.inputs.u, spec.inputs.y):
            if bus not in producers:
                raise ExportError(f"estimator input {bus!r} is not an output of the plant FMU")
        # FMI 3 wants the independent variable; the container gives it value reference 0
        variables = [ModelVariable(name="time", valueReference=0, type="Float64", causality="independent",
                                   variability="continuous")]
        mappings = {}

        def publish(name, component, variable, causality, start=None):
            container_variable = ModelVariable(name=name, valueReference=len(variables), type="Float64",
                                               causality=causality,
                                               variability="fixed" if causality == "parameter" else "continuous",
                                               initial="exact" if causality == "parameter" else None,
                                               start=None if start is None else repr(float(start)))
            variables.append(container_variable)
            mappings[container_variable] = [(component, by_name[component.name][variable])]

        for name in scenario.plant.inputs:
            publish(name, plant, name, "input", 0.0)
        for name, value in scenario.plant.parameters.items():
            publish(name, plant, name, "parameter", value)
        for bus, source in producers.items():
            publish(bus, plant, source, "output")
        for field in FUSED:
            publish(f"{spec.name}.{field}", estimator, f"fused.{field}", "output")
        def connector(component, name):
            # fmpy (0.3.32) writes a connection's type as the FMI 2 "Real", which its container
            # does not read: it expects the FMI 3 name of the same type
            return attrs.evolve(by_name[component.name][name], type="Float64")

        connections = [
            Connection(startElement=plant, startConnectors=[connector(plant, producers[spec.inputs.u])],
                       endElement=estimator, endConnectors=[connector(estimator, "me")]),
            Connection(startElement=plant, startConnectors=[connector(plant, producers[spec.inputs.y])],
                       endElement=estimator, endConnectors=[connector(estimator, "w1")]),
        ]
        # the same inner FMUs give the same container token
        token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "mnekf-cosim/container/" + scenario.name + "/" +
                                     plant.modelDescription.guid + estimator.modelDescription.guid)) + "}"
        description = ModelDescription(
            fmiVersion="3.0", modelName=f"{scenario.name}_container", instantiationToken=token,
            description=f"{scenario.name}: plant FMU and native estimator FMU in fmpy's container",
            generationTool="mnekf-cosim (cosim export-system --kind container, fmpy container_fmu)",
            coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=scenario.step),
            defaultExperiment=DefaultExperiment(startTime="0", stopTime=repr(scenario.duration),
                                                stepSize=repr(scenario.step)),
            modelVariables=variables,
            outputs=[Unknown(index=i + 1, variable=v) for i, v in enumerate(variables) if v.causality == "output"],
            initialUnknowns=[Unknown(index=i + 1, variable=v) for i, v in enumerate(variables)
                             if v.causality == "output"],
        )
        configuration = Configuration(parallelDoStep=False, modelDescription=description,
                                      components=[plant, estimator], connections=connections,
                                      variableMappings=mappings)
        unzipdir = work / "container"
        unzipdir.mkdir()
        output.parent.mkdir(parents=True, exist_ok=True)
        create_container_fmu(configuration, unzipdir, output.resolve())
    return output
