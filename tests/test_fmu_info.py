"""`cosim info FMU`: what an FMU offers a scenario's mapping, on our FMUs and third-party ones.

Third-party FMUs: the Modelica Association's Reference FMUs in tests/data/thirdparty-fmus/
(FMI 3.0 with every type and with arrays, FMI 2.0 Model Exchange only).
"""

from __future__ import annotations

import re

from conftest import ROOT
from scenario_support import cosim

THIRD_PARTY = ROOT / "tests" / "data" / "thirdparty-fmus"


def rows(text: str) -> dict[str, list[str]]:
    """The variable table by name: causality, variability, type, unit, start."""
    table = text.split("variables (", 1)[1].splitlines()[2:]
    return {cells[0]: cells[1:] for cells in (re.split(r"\s{2,}", line.strip()) for line in table)}


def test_our_plant_fmu_with_units_and_start_values():
    completed = cosim("info", ROOT / "fmus" / "TwoMassPlant.fmu")
    assert completed.returncode == 0, completed.stderr
    text = completed.stdout
    assert "FMI version      2.0" in text and "Co-Simulation (TwoMassPlant)" in text and "linux64" in text
    assert "step 0.005" in text
    variables = rows(text)
    assert variables["T2"] == ["parameter", "tunable", "Real", "s", "0.203"]
    assert variables["me"] == ["input", "continuous", "Real", "1", "0.0"]
    assert variables["w1"][:4] == ["output", "continuous", "Real", "1"]


def test_an_fmi3_fmu_shows_every_type_and_array_dimensions():
    variables = rows(cosim("info", THIRD_PARTY / "fmi3" / "Feedthrough.fmu").stdout)
    for kind in ("Float32", "Float64", "Int8", "UInt64", "Boolean", "String", "Binary", "Enumeration"):
        assert any(row[2] == kind for row in variables.values()), kind
    assert variables["Boolean_input"][:3] == ["input", "discrete", "Boolean"]
    state_space = cosim("info", THIRD_PARTY / "fmi3" / "StateSpace.fmu").stdout
    variables = rows(state_space)
    assert variables["m"][:3] == ["structuralParameter", "tunable", "UInt64"]
    assert variables["A"][2] == "Float64[n,n]" and variables["u"][2] == "Float64[m]" and variables["y"][2] == "Float64[r]"
    assert "Model Exchange (StateSpace)" in state_space


def test_a_model_exchange_only_fmu_says_so():
    text = cosim("info", THIRD_PARTY / "fmi2-me-only" / "Dahlquist.fmu").stdout
    assert "interfaces       Model Exchange (Dahlquist)" in text and "Co-Simulation" not in text


def test_a_missing_or_broken_file_is_a_one_line_error(tmp_path):
    broken = tmp_path / "broken.fmu"
    broken.write_bytes(b"not a zip")
    for path, needle in ((tmp_path / "none.fmu", "no such FMU file"), (broken, "not a readable FMU")):
        completed = cosim("info", path)
        assert completed.returncode == 2 and needle in completed.stderr and "Traceback" not in completed.stderr


def test_a_scenario_or_a_folder_is_named_for_what_it_is():
    for argument, expected in (("test4", "test4: a scenario, not an FMU; `cosim check test4`"),
                               (ROOT / "scenarios" / "test4.yaml", "a scenario, not an FMU"),
                               (ROOT / "fmus", "expected an FMU file, this is a folder")):
        completed = cosim("info", argument)
        message = completed.stderr.strip()
        assert completed.returncode == 2 and len(message.splitlines()) == 1 and expected in message, message
