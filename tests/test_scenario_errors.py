"""Every error path of a scenario: the message names the file, the key, the line and what
was expected, and no Python traceback reaches the user (acceptance 4); a run killed
midway keeps its partial results."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from cosim.scenario import load_scenario
from cosim.scenario import ScenarioError
from conftest import ROOT
from scenario_support import base_scenario, cosim, write

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run

GOOD = yaml.safe_dump(base_scenario(), sort_keys=False)


def line_of(text: str, needle: str) -> int:
    for number, line in enumerate(text.splitlines(), start=1):
        if needle in line:
            return number
    raise AssertionError(needle)


CASES = [
    # (description, replace this, with this, key in message, needle for the line, expected text)
    ("unknown key", "duration: 1.0", "duration: 1.0\nvelocity: 3", "velocity", "velocity: 3", "unknown key"),
    ("wrong type", "duration: 1.0", "duration: long", "duration", "duration: long", "valid number"),
    ("Ts <= 0", "step: 0.005", "step: 0", "step", "step: 0", "greater than 0"),
    ("negative step", "step: 0.005", "step: -0.005", "step", "step: -0.005", "greater than 0"),
    ("duration not a multiple", "duration: 1.0", "duration: 1.0023", "duration", "duration: 1.0023", "multiple of step"),
    ("T2 <= 0", "T2: 3 T2N", "T2: -1 T2N", "plant.parameters.T2", "T2: -1 T2N", "time constant > 0"),
    ("T2 zero seconds", "T2: 3 T2N", "T2: 0", "plant.parameters.T2", "T2: 0", "a load time constant from 0.000203 to 203 s"),
    ("missing FMU", "fmu: ", "fmu: /nonexistent/", "plant.fmu", "fmu: /nonexistent/", "existing FMU file"),
    ("bad initial T2", "- 6.5 T2N", "- fast", "estimators[0].initial_T2", "initial_T2", "time constant"),
    ("unknown estimator type", "type: MNEKF", "type: UKF", "estimators[0].type", "type: UKF", "expected one of 'NEKF', 'MNEKF'"),
    ("bad discretisation", "discretisation: zoh", "discretisation: rk4", "estimators[0].filter.discretisation",
     "discretisation: rk4", "euler"),
    ("negative gamma", "type: MNEKF", "type: MNEKF\n  gamma: -5", "estimators[0].gamma", "gamma: -5", "greater than 0"),
    ("Q not PSD", "discretisation: zoh", "discretisation: zoh\n    Q: [1, 1, 1, 1, -1]", "estimators[0].filter.Q",
     "Q: [1, 1, 1, 1, -1]", "positive semidefinite"),
    ("reset of a missing filter", "type: MNEKF", "type: MNEKF\n  resets: [{time: 0.5, filters: [3]}]",
     "estimators[0].resets[0].filters", "resets:", "from 1 to 2"),
    ("unknown FMU variable", "T2: 3 T2N", "T2: 3 T2N\n    J2: 4", "plant.parameters.J2", "J2: 4", "TwoMassDrive.fmu has no variable 'J2'"),
    ("unknown signal type", "type: reversal", "type: sawtooth", "signals.speed_reference.type", "type: sawtooth",
     "got 'sawtooth'"),
    ("noise of an unknown signal", "w1: 0.002", "w9: 0.002", "noise.std.w9", "w9: 0.002", "recorded signal"),
    ("duplicate estimator name", "name: NEKF", "name: MNEKF", "estimators[1].name", "name: MNEKF\n", "unique name"),
]


@pytest.mark.parametrize("description, old, new, key, needle, expected", CASES, ids=[c[0] for c in CASES])
def test_scenario_error_names_file_key_line_and_expectation(tmp_path, description, old, new, key, needle, expected):
    assert old in GOOD, old
    text = GOOD.replace(old, new, 1)
    if description == "duplicate estimator name":
        text = GOOD.replace("name: NEKF", "name: MNEKF", 1)
        needle_line = [i for i, line in enumerate(text.splitlines(), 1) if "name: MNEKF" in line][1]
    else:
        needle_line = line_of(text, needle.rstrip("\n"))
    path = write(tmp_path / "bad.yaml", text)
    completed = cosim("run", path, "--out", tmp_path / "out")
    assert completed.returncode == 2, completed.stdout + completed.stderr
    assert "Traceback" not in completed.stderr
    message = completed.stderr.strip()
    assert len(message.splitlines()) == 1, message
    assert f"{path}:{needle_line}: {key}:" in message, message
    assert expected in message, message


def test_a_misspelt_key_is_named_with_its_line_and_a_suggestion(tmp_path):
    text = GOOD.replace("duration: 1.0", "duraton: 1.0")
    path = write(tmp_path / "typo.yaml", text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}:{line_of(text, 'duraton')}: duraton: unknown key (did you mean 'duration'?)"


def test_invalid_yaml_names_the_line(tmp_path):
    path = write(tmp_path / "bad.yaml", GOOD.replace("duration: 1.0", "duration: [1.0"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert "not valid YAML" in str(info.value) and info.value.line is not None


def test_missing_required_key_and_missing_file(tmp_path):
    text = "\n".join(line for line in GOOD.splitlines() if not line.startswith("duration"))
    with pytest.raises(ScenarioError, match=r"duration: expected the run's duration in seconds"):
        load_scenario(write(tmp_path / "bad.yaml", text))
    completed = cosim("run", tmp_path / "nothing.yaml")
    assert completed.returncode == 2 and "nothing.yaml: no such file" in completed.stderr


def test_set_overrides_any_key_and_its_errors_are_named(tmp_path):
    path = write(tmp_path / "s.yaml", GOOD)
    scenario, _ = load_scenario(path, ["estimators[0].gamma=2e5", "plant.parameters.T2=2 T2N", "noise.std.w1=0.01"])
    assert scenario.estimators[0].gamma == 2e5
    assert scenario.plant.parameters["T2"] == pytest.approx(2 * 0.203)
    completed = cosim("run", path, "--set", "step=-1", "--out", tmp_path / "o")
    assert completed.returncode == 2 and "step: Input should be greater than 0" in completed.stderr
    assert "(set by --set)" in completed.stderr
    completed = cosim("run", path, "--set", "estimators[7].gamma=1", "--out", tmp_path / "o")
    assert completed.returncode == 2 and "index 7 is out of range" in completed.stderr


def test_fmu_failure_midway_keeps_partial_results(tmp_path):
    """A load torque ramp to absurd values makes the FMU's states overflow: the FMU refuses
    the step, the run stops and says why (with the FMU's log line), and what was recorded
    up to then is on disk, marked incomplete."""
    spec = base_scenario(duration=2.0, estimators=[])
    spec["signals"]["load_torque"] = {"type": "ramp", "slope": 1e306, "start": 0.5}
    # limits out of the way: the FMU's own refusal is the subject here (the limits have theirs)
    spec["plant"]["limits"] = {name: 1e308 for name in ("w1", "w2", "ms", "me")}
    path = write(tmp_path / "s.yaml", spec)
    completed = cosim("run", path, "--out", tmp_path / "out")
    assert completed.returncode == 1
    assert "Traceback" not in completed.stderr
    assert "INCOMPLETE" in completed.stdout
    assert "the plant failed at sample" in completed.stdout
    assert "; FMU log: fmi2DoStep: " in completed.stdout and "is no longer finite" in completed.stdout
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    assert status["complete"] is False
    recorded = status["samples_recorded"]
    assert 100 <= recorded < status["samples_planned"]
    assert status["stopped"]["sample"] == recorded
    rows = (tmp_path / "out" / "timeseries.csv").read_text().count("\n") - 1
    assert rows == recorded
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["complete"] is False and metrics["samples"] == recorded


def test_estimator_divergence_midway_keeps_partial_results(tmp_path):
    spec = base_scenario()
    spec["noise"] = {"seed": 1, "std": {"w1": 1e6}}  # the largest noise a scenario may declare
    for estimator in spec["estimators"]:
        estimator["filter"] = {**estimator.get("filter", {}), "R": 4e-6}  # filters that do not expect it
    path = write(tmp_path / "s.yaml", spec)
    completed = cosim("run", path, "--out", tmp_path / "out")
    assert completed.returncode == 1, completed.stderr
    # which member fails first is the noise's business; that the run names it and the sample is ours
    assert re.search(r"estimator MNEKF\.NEKF[123] diverged at sample \d+ \(t = ", completed.stdout), completed.stdout
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    assert status["complete"] is False and status["samples_recorded"] == status["stopped"]["sample"]
    # the verdict judges no diverged numbers: one warning that says so, no innovation test, no "fits"
    identification = status["identification"]
    assert not identification["trusted"] and "MNEKF" not in identification["innovations"]["estimators"]
    warnings = [w for w in identification["warnings"] if w.startswith("MNEKF:")]
    assert len(warnings) == 1 and re.match(r"MNEKF: MNEKF\.NEKF[123] diverged at \d+\.\d{3} s", warnings[0]), warnings
    assert "fit" not in next(line for line in completed.stdout.splitlines() if line.startswith("MNEKF: T2 ="))


UNKNOWN_BUS_NAMES = [
    # (key path, how to break it, needle of its line, names that must be listed)
    ("plant.inputs.mL", lambda s: s["plant"].update(inputs={"wRef": "speed_reference", "mL": "load_torqe"}),
     "mL: load_torqe", ["load_torque", "speed_reference"]),
    ("connections[0].from", lambda s: s.update(connections=[{"from": "MNEKF.T3", "to": "plant.T2"}]),
     "from: MNEKF.T3", ["MNEKF.T2"]),
    ("estimators[1].inputs.y", lambda s: s["estimators"][1].update(inputs={"u": "me", "y": "w_1"}),
     "y: w_1", ["w1", "me", "speed_reference"]),
]


@pytest.mark.parametrize("key, breaks, needle, listed", UNKNOWN_BUS_NAMES, ids=[c[0] for c in UNKNOWN_BUS_NAMES])
def test_a_name_not_on_the_bus_fails_at_load_with_its_line_and_the_names_there_are(tmp_path, key, breaks, needle, listed):
    """Every bus name is resolved before the first step: a misspelt source is never a silent 0.0."""
    scenario = base_scenario()
    breaks(scenario)
    text = yaml.safe_dump(scenario, sort_keys=False)
    path = write(tmp_path / "bus.yaml", text)
    completed = cosim("run", path, "--out", tmp_path / "out")
    assert completed.returncode == 2, completed.stdout + completed.stderr
    message = completed.stderr.strip()
    assert len(message.splitlines()) == 1 and "Traceback" not in message, message
    assert f"{path}:{line_of(text, needle)}: {key}:" in message, message
    for name in listed:
        assert name in message, (name, message)
    assert not (tmp_path / "out" / "timeseries.csv").exists()


def bad_inputs(tmp_path):
    """(what, command arguments, text expected in the one-line error) for inputs that once
    ended as an internal error or passed silently."""

    good = base_scenario()
    folder = tmp_path / "a_folder.csv"
    folder.mkdir()
    header_only = tmp_path / "header.csv"
    header_only.write_text("time,me,w1\n")
    with_nan = tmp_path / "nan.csv"
    with_nan.write_text("time,me,w1\n0,0,0\n0.005,nan,0\n0.01,0,0\n")
    recording = {"recording": None, "columns": {}}
    cases = []
    for what, path, expected in (("a recording that is a folder", folder, "is a folder"),
                                 ("a header-only recording", header_only, "at least two samples"),
                                 ("NaN in a recording", with_nan, "row 2")):
        spec = dict(good, duration=0.005, plant=dict(recording, recording=str(path)), estimators=[], noise={})
        cases.append((what, ["run", write(tmp_path / f"{len(cases)}.yaml", spec)], expected))
    csv_signal = tmp_path / "signal.csv"
    csv_signal.write_text("time,value\n0,1\n0.5,inf\n")
    spec = dict(good, signals=dict(good["signals"], speed_reference={"type": "csv", "file": str(csv_signal),
                                                                     "value_column": "value"}))
    cases.append(("inf in a CSV signal", ["run", write(tmp_path / "csv.yaml", spec)], "row 2"))
    cases.append(("duration: true", ["run", write(tmp_path / "bool.yaml", dict(good, duration=True))],
                  "got a boolean"))
    plant = dict(good["plant"], recording="x.csv")
    cases.append(("a key of another kind of plant", ["run", write(tmp_path / "kind.yaml", dict(good, plant=plant))],
                  "not a key of this kind"))
    text = yaml.safe_dump(good, sort_keys=False)
    cases.append(("a recursive YAML alias", ["run", write(tmp_path / "loop.yaml", text + "extra: &a [*a]\n")],
                  "refers to the item that contains it"))
    bomb = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 10)}]\n" for i in range(7))
    cases.append(("a YAML alias bomb", ["run", write(tmp_path / "bomb.yaml", text + bomb)], "holds more than 200,000 values"))
    study = write(tmp_path / "study.yaml", {"name": "s", "base": str(write(tmp_path / "b.yaml", good)),
                                            "axes": {"noise.seed": [1, 2]}})
    cases.append(("an unreachable scheduler", ["sweep", study, "--out", tmp_path / "sw", "--scheduler",
                                               "tcp://127.0.0.1:9"], "no Dask scheduler answers"))
    cases.append(("build-fmu to an unwritable path", ["build-fmu", "--model", "TwoMassDrive.Plant", "--modelica-path",
                                                      ROOT / "modelica", "-o", "/proc/no/plant.fmu"],
                  "cannot be written"))
    cases += newcomer_cases(tmp_path, good, study)
    return cases


def newcomer_cases(tmp_path, good: dict, study):
    """The bad inputs a newcomer met that ended as internal errors, passed silently or were
    said misleadingly (issue: a newcomer's machine)."""
    cases = []

    def scenario(name: str, **changes):
        spec = yaml.safe_load(yaml.safe_dump(good))
        for key, value in changes.items():
            target = spec
            *parents, last = key.split(".")
            for parent in parents:
                target = target.setdefault(parent, {})
            target[last] = value
        return write(tmp_path / f"{name}.yaml", spec)

    cases.append(("noise of 1e300", ["run", scenario("noise", **{"noise.std": {"w1": 1.0e300}})],
                  "noise.std.w1: Input should be less than or equal to 1000000"))
    deep = tmp_path / "deep.yaml"
    deep.write_text("name: deep\nnested: " + "[" * 5000 + "]" * 5000 + "\n")
    cases.append(("YAML nested 5000 levels", ["run", deep], "nested too deeply"))
    rows = {"header only": "time,me,w1\n", "one row": "time,me,w1\n0,0,0\n",
            "time going back": "time,me,w1\n0,0,0\n0.005,0,0\n0.0,0,0\n0.01,0,0\n"}
    for what, text in rows.items():
        log = tmp_path / f"{what.replace(' ', '_')}.csv"
        log.write_text(text)
        spec = dict(good, plant={"recording": str(log)}, noise={})
        spec.pop("duration")
        expected = "expected increasing times, row 3" if "back" in what else "expected at least two samples"
        cases.append((f"a recording: {what}, estimators with R: auto",
                      ["run", write(tmp_path / f"rec_{len(cases)}.yaml", spec)], expected))
    cases.append(("an output as a parameter", ["run", scenario("output", **{"plant.parameters.w1": 3})],
                  "plant.parameters.w1: wrong causality: 'w1' of TwoMassDrive.fmu is an output, not a parameter"))
    cases.append(("a truth that names nothing", ["run", scenario("truth", **{"truth.T2": "T9"})],
                  "truth.T2: expected a number of seconds or a parameter of the plant"))
    cases.append(("T2 of 1e300 s", ["run", scenario("heavy", **{"plant.parameters.T2": 1e300})],
                  "plant.parameters.T2: expected a load time constant from"))
    cases.append(("a step of 1e300 s", ["run", scenario("step", step=1e300)], "step: Input should be less than or "
                                                                              "equal to 1"))
    spiked = tmp_path / "spiked.csv"
    log = (ROOT / "scenarios" / "data" / "bench_log.csv").read_text().splitlines()
    row = log[601].split(",")
    row[2] = "1e30"  # speed_motor_meas_pu
    spiked.write_text("\n".join([*log[:601], ",".join(row), *log[602:]]) + "\n")
    replay = yaml.safe_load((ROOT / "scenarios" / "identify_recording.yaml").read_text())
    replay["plant"]["recording"] = str(spiked)
    cases.append(("a 1e30 spike in a bench log", ["run", write(tmp_path / "spiked.yaml", replay)],
                  "column 'speed_motor_meas_pu' has a value beyond ±1000 pu (row 601 of the data, 1e+30)"))
    cases.append(("a step of 1 us", ["run", scenario("microstep", step=1e-6)], "step: Input should be greater than "
                                                                              "or equal to 0.00001"))
    cases.append(("a duration of 10^6 s", ["run", scenario("long", duration=1e6)],
                  "duration: expected at most 10,000,000 steps of 0.005 s (cosim.scenario.checks.MAX_SAMPLES), "
                  "got 200,000,000"))
    long_key = tmp_path / "long_key.yaml"
    long_key.write_text((ROOT / "scenarios" / "test4.yaml").read_text().replace("../fmus/", f"{ROOT}/fmus/")
                        + "unknwn: [" + ",".join(["0"] * 300_000) + "]\n")
    cases.append(("an unknown key of 300 000 values", ["run", long_key], "holds more than 200,000 values, where a "
                                                                            "scenario has hundreds: a long table"))
    cases.append(("plant.mechanics naming J1 twice", ["run", ROOT / "scenarios" / "vendor_si.yaml", "--set",
                                                     "plant.mechanics.T2=J1"],
                  "plant.mechanics: T2 and T1 both name 'J1'; expected a parameter of its own"))
    fifo, loop, folder_arg = tmp_path / "fifo.yaml", tmp_path / "cycle_a.yaml", tmp_path / "a_folder"
    os.mkfifo(fifo)
    loop.symlink_to(tmp_path / "cycle_b.yaml")
    (tmp_path / "cycle_b.yaml").symlink_to(loop)
    folder_arg.mkdir()
    huge = tmp_path / "huge.yaml"
    huge.write_text("name: huge\nvalues: [" + ", ".join(["0.5"] * 400_000) + "]\n")
    for what, argument, expected in (("a FIFO", fifo, "this is a device, pipe or socket"),
                                     ("/dev/zero", "/dev/zero", "this is a device, pipe or socket"),
                                     ("a link that loops", loop, "cannot be read (Too many levels of symbolic links)"),
                                     ("a folder", folder_arg, "expected a scenario file, this is a folder"),
                                     ("-", "-", "not from standard input"),
                                     ("a 1.9 MiB YAML file", huge, "expected a YAML file of at most 1 MiB, it has 1.9")):
        cases.append((f"the scenario is {what}", ["run", argument], expected))
    fmu = ["export-estimator", ROOT / "scenarios" / "test4.yaml", "-o"]
    cases.append(("export-estimator -o ''", [*fmu, ""], "expected the .fmu file to write"))
    folder = tmp_path / "DIR"
    folder.mkdir()
    cases.append(("export-system -o DIR", ["export-system", ROOT / "scenarios" / "test4.yaml", "-o", folder],
                  "not a folder"))
    design = ["design", "--interval", "1", "5", "--workers", "0", "--out", tmp_path / "design"]
    cases.append(("design --max-error nan", [*design, "--max-error", "nan"], "expected a positive, finite T2 error"))
    cases.append(("design --grid 1", [*design, "--max-error", "1", "--grid", "1"], "expected at least 2 true T2 values"))
    other = tmp_path / "other_sweep"
    other.mkdir()
    (other / "sweep.csv").write_text("case,case_id,status,path,error\n")
    (other / "sweep.json").write_text('{"study": "another", "base": "/elsewhere/base.yaml"}\n')
    cases.append(("design on another study's sweep", [*design, "--max-error", "1", "--sweep", other / "sweep.csv"],
                  "the sweep was run on /elsewhere/base.yaml"))
    cases.append(("a scheduler address that is none", ["sweep", study, "--out", tmp_path / "sw2", "--scheduler",
                                                       "notaurl"], "expected a Dask scheduler address"))
    return cases


def test_bad_inputs_are_one_line_errors(tmp_path):
    """Each case a command of its own (four at a time); every case that is not a one-line error
    with its expected text is reported."""
    from concurrent.futures import ThreadPoolExecutor

    cases = bad_inputs(tmp_path)

    def verdict(numbered):
        i, (what, arguments, expected) = numbered
        completed = cosim(*arguments, *(["--out", tmp_path / f"out{i}"] if arguments[0] == "run" else []))
        message = completed.stderr.strip()
        if completed.returncode != 2 or len(message.splitlines()) != 1 or expected not in message:
            return f"{what}: exit {completed.returncode}, {message[-500:] or completed.stdout[-300:]!r}"
        return None

    with ThreadPoolExecutor(4) as pool:
        failures = [v for v in pool.map(verdict, enumerate(cases)) if v]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("out, expected", [("/", "not the root of the file system"),
                                          ("a" * 300, "cannot be used (File name too long)")],
                         ids=["the root", "a name too long"])
def test_an_out_that_cannot_hold_results_is_one_line(tmp_path, out, expected):
    completed = cosim("run", ROOT / "scenarios" / "test4.yaml", "--no-figures", "--out", out, cwd=tmp_path)
    message = completed.stderr.strip()
    assert completed.returncode == 2 and len(message.splitlines()) == 1 and expected in message, message
    assert list(tmp_path.iterdir()) == []


def test_a_terminal_that_cannot_take_the_output_is_no_internal_error(tmp_path):
    """An ASCII terminal gets the table's Δ escaped; a standard output that fails (/dev/full)
    is one line, after the results were written; a deleted current folder is one line."""
    test4 = ROOT / "scenarios" / "test4.yaml"
    ascii_run = subprocess.run([sys.executable, "-m", "cosim.cli", "run", test4, "--no-figures", "--out", tmp_path / "a"],
                               capture_output=True, env=dict(os.environ, PYTHONIOENCODING="ascii"))
    assert ascii_run.returncode == 0, ascii_run.stderr
    assert ascii_run.stdout.decode("ascii").split()[0] == "\\u0394w1"
    with open("/dev/full", "w") as full:
        failed = subprocess.run([sys.executable, "-m", "cosim.cli", "run", test4, "--no-figures", "--out",
                                 tmp_path / "b"], stdout=full, stderr=subprocess.PIPE, text=True)
    assert failed.returncode == 2 and failed.stderr == ("cosim run: error: its output cannot be written "
                                                        "(No space left on device)\n"), failed.stderr
    assert json.loads((tmp_path / "b" / "run.json").read_text())["complete"]
    gone = tmp_path / "gone"
    gone.mkdir()
    script = (f"import os, sys; os.chdir({str(gone)!r}); os.rmdir({str(gone)!r}); "
              f"from cosim.cli import main; sys.exit(main(['run', {str(test4)!r}]))")
    orphan = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert orphan.returncode == 2 and orphan.stderr == ("cosim: error: the current folder no longer exists; cd into "
                                                        "one that does\n"), orphan.stderr


def test_the_default_scenarios_are_found_from_any_directory(tmp_path):
    completed = cosim("design", "--max-error", "10", "--interval", "1", "5", "--search-up-to", "2", "--grid", "2",
                      "--workers", "0", "--out", tmp_path / "design", cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert (tmp_path / "design" / "design.json").exists()


def test_mapping_numbers_may_be_arithmetic_and_anything_else_is_a_clear_error(tmp_path):
    """``scale: 1/151.8`` as a unit conversion is derived (the documentation's vendor mapping)."""
    spec = base_scenario()
    spec["plant"]["outputs"] = {"w1": {"source": "w1", "scale": "1/151.8"}, "w2": "w2", "ms": "ms",
                                "me": {"source": "me", "scale": "2*(1.5 - 1)", "offset": "-1e-3"}}
    scenario, _ = load_scenario(write(tmp_path / "ok.yaml", spec))
    assert scenario.plant.outputs["w1"].scale == 1 / 151.8
    assert (scenario.plant.outputs["me"].scale, scenario.plant.outputs["me"].offset) == (1.0, -1e-3)
    for bad in ("1/0", "__import__('os')", "151.8 rad/s"):
        spec["plant"]["outputs"]["w1"]["scale"] = bad
        with pytest.raises(ScenarioError) as info:
            load_scenario(write(tmp_path / "bad.yaml", spec))
        assert "plant.outputs.w1.scale" in str(info.value) and "arithmetic on numbers" in str(info.value)
        assert info.value.line is not None


def test_a_misspelt_R_and_a_mapping_without_source_name_their_keys(tmp_path):
    spec = base_scenario()
    spec["estimators"][0]["filter"]["R"] = "atuo"
    with pytest.raises(ScenarioError, match=r"estimators\[0\]\.filter\.R: expected a variance > 0 \(pu\^2\) or auto"):
        load_scenario(write(tmp_path / "r.yaml", spec))
    spec = base_scenario()
    spec["plant"]["outputs"] = {"w1": {"scale": 2}}
    with pytest.raises(ScenarioError, match=r"plant\.outputs\.w1\.source: required key is missing"):
        load_scenario(write(tmp_path / "m.yaml", spec))
    spec = base_scenario(connections=[{"to": "plant.T2"}])
    with pytest.raises(ScenarioError, match=r"connections\[0\]\.from: required key is missing"):
        load_scenario(write(tmp_path / "c.yaml", spec))


@pytest.mark.parametrize("change, expected", [
    ("gap", "the recording's times are 0.005 s apart but for 1 step: a gap of 1.005 s from row 800 (3.995 s) to "
            "row 801"),
    ("jitter", "the recording's sample time jitters: "),
    ("another grid", "expected the recording's sample time, 0.01 s"),
], ids=["a 1 s gap", "10 % jitter", "logged at 10 ms"])
def test_a_bench_log_off_its_grid_says_how(tmp_path, change, expected):
    """The shipped bench log with its time column changed as loggers change it: each says
    what is wrong with the times and where, at the scenario's step."""
    import pandas as pd

    log = pd.read_csv(ROOT / "scenarios" / "data" / "bench_log.csv")
    t = log["t_s"].to_numpy().copy()
    if change == "gap":
        t[800:] += 1.0
    elif change == "jitter":
        t = t + np.random.default_rng(1).uniform(-0.05, 0.05, len(t)) * 0.005
    else:
        t = 2 * t
    log["t_s"] = t
    log.to_csv(tmp_path / "log.csv", index=False)
    scenario = yaml.safe_load((ROOT / "scenarios" / "identify_recording.yaml").read_text())
    scenario["plant"]["recording"] = str(tmp_path / "log.csv")
    scenario["duration"] = 6.0
    completed = cosim("run", write(tmp_path / "s.yaml", scenario), "--out", tmp_path / "out", "--no-figures")
    message = completed.stderr.strip()
    assert completed.returncode == 2 and len(message.splitlines()) == 1 and "step: " + expected in message, message


def test_a_bench_log_with_epoch_time_stamps_replays_as_from_zero(tmp_path):
    """Times near 10^9 s resolve 1.2e-7 s: the grid is there, within what the column can say."""
    import pandas as pd

    log = pd.read_csv(ROOT / "scenarios" / "data" / "bench_log.csv")
    scenario = yaml.safe_load((ROOT / "scenarios" / "identify_recording.yaml").read_text())
    results = {}
    for offset in (0.0, 1.7e9):
        shifted = log.assign(t_s=log["t_s"] + offset)
        shifted.to_csv(tmp_path / f"log{offset:g}.csv", index=False, float_format="%.17g")
        scenario["plant"]["recording"] = str(tmp_path / f"log{offset:g}.csv")
        out = tmp_path / f"out{offset:g}"
        completed = cosim("run", write(tmp_path / f"s{offset:g}.yaml", scenario), "--out", out, "--no-figures")
        assert completed.returncode == 0, completed.stderr
        results[offset] = json.loads((out / "metrics.json").read_text())["absolute"]
    assert results[1.7e9] == results[0.0]


def _bench_log_scenario(tmp_path, name: str, write_log) -> Path:
    """identify_recording on the shipped bench log as ``write_log(log, path)`` writes it."""
    import pandas as pd

    log = pd.read_csv(ROOT / "scenarios" / "data" / "bench_log.csv")
    write_log(log, tmp_path / name)
    scenario = yaml.safe_load((ROOT / "scenarios" / "identify_recording.yaml").read_text())
    scenario["plant"]["recording"] = str(tmp_path / name)
    return write(tmp_path / f"{name}.yaml", scenario)


def test_a_bench_log_separated_by_semicolons_or_tabs_or_with_a_text_column_replays_the_same(tmp_path):
    writers = {"comma.csv": lambda log, path: log.to_csv(path, index=False),
               "semicolon.csv": lambda log, path: log.to_csv(path, sep=";", index=False),
               "tab.csv": lambda log, path: log.to_csv(path, sep="\t", index=False),
               "note.csv": lambda log, path: log.assign(note="bench 2").to_csv(path, index=False)}
    metrics = {}
    for name, writer in writers.items():
        out = tmp_path / f"out_{name}"
        completed = cosim("run", _bench_log_scenario(tmp_path, name, writer), "--out", out, "--no-figures")
        assert completed.returncode == 0, completed.stderr
        metrics[name] = (out / "metrics.json").read_text()
    assert len(set(metrics.values())) == 1


def test_a_bench_log_that_is_not_numbers_says_where(tmp_path):
    import scipy.io

    def units(log, path):
        log.to_csv(path, index=False)
        lines = path.read_text().splitlines()
        path.write_text("\n".join([lines[0], "s,pu,pu,pu,pu,pu", *lines[1:]]) + "\n")

    def matrix(log, path):
        scipy.io.savemat(path, {"t_s": log["t_s"].to_numpy(), "torque_ref_pu": log["torque_ref_pu"].to_numpy(),
                                "speed_motor_pu": np.vstack([log["speed_motor_pu"], log["speed_load_pu"]])})

    cases = {"units.csv": (units, "column 't_s' (role time): row 1 of the data is not a number ('s') (a units row "
                                  "under the header? remove it)"),
             "text.csv": (lambda log, path: log.assign(torque_ref_pu=log["torque_ref_pu"].astype(object).where(
                              log.index != 5, "ovf")).to_csv(path, index=False),
                          "column 'torque_ref_pu' (role me): row 6 of the data is not a number ('ovf')"),
             "text.mat": (lambda log, path: log.to_csv(path, index=False),
                          "not a MAT file that scipy can read"),
             "matrix.mat": (matrix, "column 'speed_motor_pu' (role w1): a 2 × 1601 matrix; expected one variable per "
                                    "signal"),
             "still.csv": (lambda log, path: log.assign(speed_motor_meas_pu=0.0).to_csv(path, index=False),
                           "plant.columns.w1_measured: the speed column 'speed_motor_meas_pu' is 0 throughout the 1601 "
                           "samples: the drive did not move in this log")}
    for name, (writer, expected) in cases.items():
        completed = cosim("run", _bench_log_scenario(tmp_path, name, writer), "--out", tmp_path / "out", "--no-figures")
        message = completed.stderr.strip()
        assert completed.returncode == 2 and len(message.splitlines()) == 1 and expected in message, (name, message)
