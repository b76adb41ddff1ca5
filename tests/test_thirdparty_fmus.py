"""Third-party FMUs in our master: the Modelica Association's Reference FMUs
(tests/data/thirdparty-fmus/) through scenarios, against fmpy.simulate_fmu on the same FMU
with the same steps.

fmpy's co-simulation loop reads an FMU's outputs before it sets the inputs of the same
instant, our master after (the inputs of t_k, then the outputs of t_k, see the documentation's
stepping order); for an output that depends directly on an input the two differ at the
instants where the input changes, so those comparisons use FMUs or settings without
direct feedthrough, and the feedthrough is checked on its own.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from fmpy import simulate_fmu

from conftest import ROOT
from cosim.run import run_scenario
from cosim.scenario import ScenarioError
from scenario_support import write

FMUS = ROOT / "tests" / "data" / "thirdparty-fmus"


def scenario(tmp_path, fmu, step, duration, parameters=None, inputs=None, outputs=None, signals=None, name="third"):
    return write(tmp_path / f"{name}.yaml", {
        "name": name, "step": step, "duration": duration,
        "plant": {"fmu": str(fmu), "parameters": parameters or {}, "inputs": inputs or {}, "outputs": outputs or {}},
        "signals": signals or {}, "truth": {"mL": None, "T2": None}, "estimators": [],
        "outputs": {"formats": ["csv"], "figures": False}})


def test_fmi3_arrays_map_element_wise_and_match_fmpy(tmp_path):
    """StateSpace (FMI 3.0, x' = Ax + Bu, y = Cx + Du): parameters and inputs set element by
    element (u[2] left at its start value), outputs y[1..3] on the bus."""
    A = np.array([[-1.0, 0.5, 0.0], [0.0, -2.0, 0.0], [0.0, 0.3, -0.5]])
    parameters = {f"A[{i + 1},{j + 1}]": float(A[i, j]) for i in range(3) for j in range(3)}
    parameters.update({f"D[{i},{i}]": 0.0 for i in (1, 2, 3)})
    parameters["x0[1]"] = 1.0
    path = scenario(tmp_path, FMUS / "fmi3" / "StateSpace.fmu", 0.01, 2.0, parameters,
                    {"u[1]": "one", "u[3]": "stepped"}, {"w1": "y[1]", "w2": "y[2]", "ms": "y[3]"},
                    {"one": {"type": "constant", "value": 1.0}, "stepped": {"type": "steps", "steps": [[1.0, 2.0]]}})
    ours = run_scenario(path, out=tmp_path / "run", figures=False)
    time = ours.columns["time"]
    u = np.zeros(len(time), dtype=[("time", float), ("u", float, (3,))])
    u["time"], u["u"][:, 0], u["u"][:, 1], u["u"][:, 2] = time, 1.0, 2.0, np.where(time >= 1.0 - 1e-12, 2.0, 0.0)
    reference = simulate_fmu(str(FMUS / "fmi3" / "StateSpace.fmu"), fmi_type="CoSimulation", input=u, output=["y"],
                             start_values={"A": A.ravel().tolist(), "D": [0.0] * 9, "x0": [1.0, 0.0, 0.0]},
                             output_interval=0.01, stop_time=2.0)
    assert len(reference) == len(time)
    got = np.column_stack([ours.columns[n] for n in ("w1", "w2", "ms")])
    assert np.abs(got - reference["y"]).max() <= 1e-12
    assert np.ptp(got[:, 2]) > 0.5  # the stepped input moves y[3]


@pytest.mark.parametrize("fmu, outputs", [("BouncingBall", {"h": "h", "v": "v"}), ("Stair", {"counter": "counter"}),
                                          ("VanDerPol", {"x0": "x0", "x1": "x1"})])
def test_fmi3_fmus_with_events_match_fmpy(tmp_path, fmu, outputs):
    """BouncingBall (state events), Stair (time events, an Int32 output): the FMU handles its
    events inside doStep (no event mode), as in fmpy's own co-simulation."""
    path = scenario(tmp_path, FMUS / "fmi3" / f"{fmu}.fmu", 0.1, 3.0, outputs=outputs)
    ours = run_scenario(path, out=tmp_path / "run", figures=False)
    reference = simulate_fmu(str(FMUS / "fmi3" / f"{fmu}.fmu"), fmi_type="CoSimulation", output_interval=0.1,
                             stop_time=3.0, output=list(outputs.values()))
    for bus, variable in outputs.items():
        assert np.array_equal(ours.columns[bus], np.asarray(reference[variable], dtype=float)), variable
    if fmu == "Stair":
        assert ours.columns["counter"][-1] > ours.columns["counter"][0]  # it counted


@pytest.mark.parametrize("version", ["fmi3", "fmi2"])
def test_every_numeric_type_passes_through_the_bus(tmp_path, version):
    """Feedthrough copies each input to its output in the same step: Float32 rounds to single
    precision, integers to the nearest one, a Boolean is 1 or 0."""
    kinds = (["Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Boolean"]
             if version == "fmi3" else ["Float64", "Int32", "Boolean"])
    names = {"Float32": "Float32_continuous", "Float64": "Float64_continuous"} if version == "fmi3" else \
        {"Float64": "Float64_continuous", "Int32": "Int32", "Boolean": "Boolean"}
    inputs, outputs = {}, {}
    for kind in kinds:
        stem = names.get(kind, kind)
        inputs[f"{stem}_input"] = "value"
        outputs[f"out_{kind}"] = f"{stem}_output"
    path = scenario(tmp_path, FMUS / version / "Feedthrough.fmu", 0.1, 0.5, inputs=inputs, outputs=outputs,
                    signals={"value": {"type": "table", "points": [[0.0, 0.0], [0.5, 5.0]]}})
    result = run_scenario(path, out=tmp_path / "run", figures=False)
    frame = pd.read_csv(tmp_path / "run" / "timeseries.csv")
    value = result.columns["value"]
    for kind in kinds:
        got = frame[f"out_{kind}"].to_numpy()
        if kind == "Float64":
            expected = value
        elif kind == "Float32":
            expected = value.astype(np.float32).astype(float)
        elif kind == "Boolean":
            expected = (value != 0).astype(float)
        else:
            expected = np.round(value)
        assert np.array_equal(got, expected), (kind, got, expected)


def test_what_the_bus_cannot_carry_or_the_fmu_lacks_is_a_clear_error(tmp_path):
    state_space = FMUS / "fmi3" / "StateSpace.fmu"
    with pytest.raises(ScenarioError, match=r"plant\.outputs\.w1: StateSpace\.fmu: 'y' is an array \(Float64\[3\]\): "
                                            r"map its elements, y\[1\] \.\.\. y\[3\]"):
        run_scenario(scenario(tmp_path, state_space, 0.1, 1.0, outputs={"w1": "y"}), out=tmp_path / "a")
    with pytest.raises(ScenarioError, match=r"'String_input' is a String variable"):
        run_scenario(scenario(tmp_path, FMUS / "fmi3" / "Feedthrough.fmu", 0.1, 1.0,
                              inputs={"String_input": "one"}, signals={"one": {"type": "constant", "value": 1.0}}),
                     out=tmp_path / "b")
    with pytest.raises(ScenarioError, match=r"has no variable 'x9' \(did you mean 'x'\?\); it has time, m, n, r, .*u\[3\], y\[3\]"):
        run_scenario(scenario(tmp_path, state_space, 0.1, 1.0, outputs={"w1": "x9"}), out=tmp_path / "c")


def test_structural_parameters_are_set_in_configuration_mode(tmp_path):
    """m of StateSpace is set between enterConfigurationMode and exitConfigurationMode, before
    initialisation. This build of the Reference FMUs refuses every fmi3SetUInt64 with nValues
    equal to the number of values (its setter counts the value before checking the count,
    'Expected nValues >= 2 but was 1'); that refusal is quoted, at the parameter's key. Set
    outside configuration mode the FMU would say "Structural variables can only be set in
    Configuration Mode"."""
    path = scenario(tmp_path, FMUS / "fmi3" / "StateSpace.fmu", 0.1, 1.0, parameters={"m": 2})
    with pytest.raises(ScenarioError) as error:
        run_scenario(path, out=tmp_path / "run")
    message = str(error.value)
    assert "plant.parameters" in message and "setting structural parameters failed" in message
    assert "Expected nValues >= 2 but was 1" in message and "Configuration Mode" not in message


# the bus names are their own (a speed or torque name of the drive would ask for a speed's or torque's unit)
OUTPUTS = {"BouncingBall": {"h": "h", "v": "v"}, "VanDerPol": {"x0": "x0", "x1": "x1"}, "Dahlquist": {"x": "x"},
           "Stair": {"counter": "counter"}}
EVERY_FMU = [(folder, fmu) for folder, fmus in (("fmi3", ("BouncingBall", "VanDerPol", "Dahlquist", "Stair")),
                                                ("fmi2", ("BouncingBall", "VanDerPol", "Dahlquist")),
                                                ("fmi2-me-only", ("BouncingBall", "VanDerPol", "Dahlquist")))
             for fmu in fmus]


@pytest.mark.parametrize("interface", ["co-simulation", "model-exchange"])
@pytest.mark.parametrize("folder, fmu", EVERY_FMU, ids=[f"{f}/{m}" for f, m in EVERY_FMU])
def test_every_reference_fmu_through_each_of_its_interfaces_matches_fmpy(tmp_path, folder, fmu, interface):
    """Co-Simulation against fmpy's co-simulation; Model Exchange (CVODE, fmpy's default
    tolerance and largest step) against fmpy's Model Exchange, events included. An ME-only
    FMU refuses Co-Simulation with a clear error."""
    path = FMUS / folder / f"{fmu}.fmu"
    outputs = OUTPUTS[fmu]
    spec = scenario(tmp_path, path, 0.1, 3.0, inputs={}, outputs=outputs)
    if folder == "fmi2-me-only" and interface == "co-simulation":
        with pytest.raises(ScenarioError, match=rf"plant\.interface: {fmu}\.fmu has no co-simulation interface; "
                                                r"it has model-exchange \(interface: auto takes what there is\)"):
            run_scenario(spec, ["plant.interface=co-simulation"], out=tmp_path / "run")
        return
    ours = run_scenario(spec, [f"plant.interface={interface}"], out=tmp_path / "run", figures=False)
    kind = "CoSimulation" if interface == "co-simulation" else "ModelExchange"
    reference = simulate_fmu(str(path), fmi_type=kind, output_interval=0.1, stop_time=3.0,
                             output=list(outputs.values()), record_events=False)
    assert len(reference) == len(ours.columns["time"])
    for bus, variable in outputs.items():
        expected = np.asarray(reference[variable], dtype=float)
        assert np.allclose(ours.columns[bus], expected, rtol=0, atol=1e-12), (variable, np.abs(ours.columns[bus] - expected).max())


def test_an_me_only_fmu_steps_with_auto_and_with_forward_euler(tmp_path):
    path = FMUS / "fmi2-me-only" / "VanDerPol.fmu"
    spec = scenario(tmp_path, path, 0.1, 2.0, inputs={}, outputs=OUTPUTS["VanDerPol"])
    auto = run_scenario(spec, out=tmp_path / "auto", figures=False)
    status = (tmp_path / "auto" / "run.json").read_text()
    assert auto.complete and '"interface": "model-exchange"' in status
    euler = run_scenario(spec, ["plant.solver={method: euler, step: 0.001}"], out=tmp_path / "euler", figures=False)
    # fmpy's Euler takes one step per output interval: ask it for every millisecond
    reference = simulate_fmu(str(path), fmi_type="ModelExchange", solver="Euler", output_interval=0.001,
                             stop_time=2.0, output=["x0", "x1"], record_events=False)[::100]
    assert np.allclose(euler.columns["x0"], reference["x0"], rtol=0, atol=1e-12)
    # and Euler at 1 ms is not CVODE: the two runs differ, by about what Euler's error is
    assert 1e-5 < np.abs(euler.columns["x0"] - auto.columns["x0"]).max() < 1e-1
    with pytest.raises(ScenarioError, match=r"plant\.solver: .*method euler needs its fixed step"):
        run_scenario(spec, ["plant.solver={method: euler}"], out=tmp_path / "bad")
