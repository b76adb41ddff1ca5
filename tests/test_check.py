"""`cosim check SCENARIO`: every problem of a scenario's FMU bindings in one pass, nothing run."""

from __future__ import annotations

import zipfile

import pytest

from conftest import ROOT
from scenario_support import cosim, write

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run

FMUS = ROOT / "tests" / "data" / "thirdparty-fmus"


def without_binaries(source, target):
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for info in old.infolist():
            if not info.filename.startswith("binaries/"):
                new.writestr(info, old.read(info.filename))
    return target


def test_every_problem_is_listed_in_one_pass_with_its_line(tmp_path):
    spec = {
        "name": "broken", "step": 0.005, "duration": 1.0,
        "plant": {"fmu": str(ROOT / "fmus" / "TwoMassPlant.fmu"),
                  "parameters": {"T2": "2 T2N", "J9": 1.0},                      # a missing variable
                  "inputs": {"me": "me", "mL": "load_torque", "w1": "speed_reference"},  # w1 is an output
                  "outputs": {"w1": "w1", "w2": "w2", "ms": "ms"}},
        "components": [
            {"name": "ball", "fmu": str(FMUS / "fmi2" / "BouncingBall.fmu"), "outputs": {"me": "h"}},  # a length
            {"name": "vdp", "fmu": str(FMUS / "fmi2-me-only" / "VanDerPol.fmu"), "interface": "co-simulation"},
            {"name": "dq", "fmu": str(without_binaries(FMUS / "fmi2" / "Dahlquist.fmu", tmp_path / "Dahlquist.fmu"))},
        ],
        "signals": {"speed_reference": {"type": "constant", "value": 1.0},
                    "load_torque": {"type": "constant", "value": 0.0}},
        "estimators": [{"name": "NEKF", "type": "NEKF", "initial_T2": "2 T2N"}],
    }
    path = write(tmp_path / "broken.yaml", spec)
    completed = cosim("check", path)
    assert completed.returncode == 1 and "Traceback" not in completed.stderr
    lines = completed.stdout.strip().splitlines()
    assert len(lines) == 5, lines
    text = "\n".join(lines)
    assert "plant.parameters.J9: TwoMassPlant.fmu has no variable 'J9'" in text and "it has T1, T2" in text
    assert "plant.inputs.w1: wrong causality: 'w1' of TwoMassPlant.fmu is an output, not an input" in text
    assert "components[0].outputs.me: unit mismatch: me is a torque; 'h' of BouncingBall.fmu is in m, of dimension m" in text
    assert "components[1].interface: VanDerPol.fmu has no co-simulation interface; it has model-exchange" in text
    assert "components[2].fmu: Dahlquist.fmu has no binary for this platform" in text and "fmpy compile" in text
    assert all(line.startswith(str(path)) for line in lines)  # each with its file (and line)
    assert "5 problems" in completed.stderr


def test_a_scenario_that_resolves_and_an_SI_speed_without_its_scale(tmp_path):
    completed = cosim("check", ROOT / "scenarios" / "test4.yaml")
    assert completed.returncode == 0 and "every mapping resolves" in completed.stdout
    spec = {"name": "si", "step": 0.1, "duration": 1.0,
            "plant": {"fmu": str(FMUS / "fmi3" / "BouncingBall.fmu"), "inputs": {}, "outputs": {"w1": "v"}},
            "truth": {"mL": None, "T2": None}, "estimators": []}
    completed = cosim("check", write(tmp_path / "si.yaml", spec))
    # v is in m/s: a speed of another kind than rad/s, but of the dimension 1/s only with rad; m/s is not 1/s
    assert completed.returncode == 1 and "unit mismatch: w1 is a speed; 'v' of BouncingBall.fmu is in m/s" in completed.stdout
    # with the drive's base the run converts what the FMU declares: nothing for check to report
    assert cosim("check", ROOT / "scenarios" / "vendor_si.yaml").returncode == 0
    bad = cosim("check", ROOT / "scenarios" / "test4.yaml", "--set", "plant.fmu=nowhere.fmu")
    assert bad.returncode == 1 and "plant.fmu: expected an existing FMU file" in bad.stdout


def rewritten(source, target, change):
    """A copy of the FMU ``source`` with ``change(name, data) -> data`` applied to each member."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for info in old.infolist():
            new.writestr(info, change(info.filename, old.read(info.filename)))
    return target


def broken_plants(tmp_path):
    """TwoMassPlant.fmu broken as a vendor's download or a mistaken rebuild breaks it."""
    import re

    source = ROOT / "fmus" / "TwoMassPlant.fmu"
    binary = "binaries/linux64/TwoMassPlant.so"
    foreign = open("/bin/true", "rb").read() if __import__("os").path.exists("/bin/true") else b"\x7fELF"
    return {
        "garbage binary": rewritten(source, tmp_path / "garbage.fmu",
                                    lambda n, d: b"not a shared library at all" if n == binary else d),
        "truncated binary": rewritten(source, tmp_path / "truncated.fmu", lambda n, d: d[:4096] if n == binary else d),
        "foreign binary": rewritten(source, tmp_path / "foreign.fmu", lambda n, d: foreign if n == binary else d),
        "wrong GUID": rewritten(source, tmp_path / "guid.fmu", lambda n, d: re.sub(
            rb'guid="[^"]*"', b'guid="{00000000-0000-0000-0000-000000000000}"', d) if n == "modelDescription.xml" else d),
        "bad value reference": rewritten(source, tmp_path / "vr.fmu", lambda n, d: re.sub(
            rb'(name="w1"[^>]*valueReference=")\d+"', rb'\g<1>987654"', re.sub(
                rb'(valueReference=")\d+("[^>]*name="w1")', rb'\g<1>987654\2', d)) if n == "modelDescription.xml" else d),
    }


def test_check_refuses_what_the_run_refuses_before_its_first_step(tmp_path):
    """A binary that does not load, a GUID the binary refuses, a value reference it does not
    know: `cosim check` reports each at the key where `cosim run` stops, one line, exit 1."""
    for what, fmu in broken_plants(tmp_path).items():
        text = (ROOT / "scenarios" / "test1.yaml").read_text().replace("../fmus/", f"{ROOT}/fmus/")
        path = write(tmp_path / f"{fmu.stem}.yaml", text.replace(f"{ROOT}/fmus/TwoMassPlant.fmu", str(fmu)))
        run = cosim("run", path, "--out", tmp_path / f"out_{fmu.stem}", "--no-figures")
        assert run.returncode == 2 and "Traceback" not in run.stderr, (what, run.stderr)
        check = cosim("check", path)
        assert check.returncode == 1 and "Traceback" not in check.stderr + check.stdout, (what, check.stdout)
        run_line = run.stderr.strip().splitlines()[-1].removeprefix("cosim run: error: ")
        assert check.stdout.strip().splitlines() == [run_line], what


def test_the_run_refuses_what_check_refuses_at_the_same_line(tmp_path):
    """One set of refusals: an output of the FMU mapped as its input (the run once diverged at
    6 s and still said the model fits), an input mapped as an output, a missing variable."""
    test4 = (ROOT / "scenarios" / "test4.yaml").read_text().replace("../fmus/", f"{ROOT}/fmus/")
    import yaml

    base = yaml.safe_load(test4)
    cases = {"an output as an input": ("inputs", {"w1": "speed_reference"}),
             "an input as an output": ("outputs", {"w1": "me"}),
             "no such variable": ("parameters", {"J9": 1.0})}
    for what, (group, change) in cases.items():
        spec = yaml.safe_load(yaml.safe_dump(base))
        spec["plant"].setdefault(group, {}).update(change)
        path = write(tmp_path / f"{group}.yaml", spec)
        check = cosim("check", path)
        assert check.returncode == 1, (what, check.stdout, check.stderr)
        run = cosim("run", path, "--out", tmp_path / f"out_{group}", "--no-figures")
        assert run.returncode == 2 and not (tmp_path / f"out_{group}").exists(), (what, run.stdout[-300:], run.stderr)
        first = check.stdout.strip().splitlines()[0]
        assert run.stderr.strip().removeprefix("cosim run: error: ").startswith(first), (what, run.stderr, first)
