"""What a newcomer reads: the summary, the warnings, the help and the progress say what the
documentation says they say."""

from __future__ import annotations

import re

import pytest
import yaml

from conftest import ROOT
from scenario_support import base_scenario, cosim, write


def test_the_summary_gives_T2_to_four_digits_and_its_error_against_a_known_truth(tmp_path):
    completed = cosim("run", ROOT / "scenarios" / "test4.yaml", "--out", tmp_path / "out", "--no-figures")
    assert completed.returncode == 0, completed.stderr
    line = next(line for line in completed.stdout.splitlines() if line.startswith("MNEKF: T2 = "))
    match = re.fullmatch(r"MNEKF: T2 = (\d\.\d{4}) s ± [\d.]+ % \(2σ, an upper bound\); true (0\.406) s: ([+-]\d+\.\d) %; "
                         r"given Tc = 0\.0026 s \(T2 moves (\d\.\d) % per % of error in Tc; a Tc 25 % off ruled out by the data\); "
                         r"the model fits the data \(innovation test\)", line)
    assert match, line
    assert float(match[3]) == pytest.approx(100 * (float(match[1]) / 0.406 - 1), abs=0.06)
    assert float(match[4]) == pytest.approx(1 + float(match[1]) / 0.203, abs=0.06)  # 1 + T2/T1


def test_a_recording_without_truth_has_no_error_in_its_summary(tmp_path):
    spec = yaml.safe_load((ROOT / "scenarios" / "identify_recording.yaml").read_text())
    spec["plant"]["recording"] = str(ROOT / "scenarios" / "data" / "bench_log.csv")
    spec["plant"].pop("T2", None)
    spec["truth"] = {"T2": None}
    completed = cosim("run", write(tmp_path / "r.yaml", spec), "--out", tmp_path / "out", "--no-figures")
    assert completed.returncode == 0, completed.stderr
    line = next(line for line in completed.stdout.splitlines() if line.startswith("MNEKF: T2 = "))
    assert "true" not in line


def test_the_slow_paper_variant_prints_its_warnings(tmp_path):
    """The documentation: every run of the slow variant ends with the warning not to trust it."""
    completed = cosim("paper-tests", "--variant", "slow", "--out", tmp_path / "slow")
    assert completed.returncode == 0, completed.stderr
    warned = {m for m in re.findall(r"^warning: (MNEKF): ", completed.stderr, flags=re.M)}
    assert warned == {"MNEKF"} and completed.stderr.count("warning: MNEKF") >= 4


def test_the_adaptive_table_says_the_fixed_runs_T2_is_not_used_by_its_loop(tmp_path):
    completed = cosim("adaptive", "--out", tmp_path / "adaptive")
    assert completed.returncode == 0, completed.stderr
    rows = {line.split()[0]: line for line in completed.stdout.splitlines() if line.split()}
    assert "(identified, not used by the loop)" in rows["fixed"]
    assert "not used" not in rows["MNEKF"]
    assert "warning: MNEKF" in completed.stderr  # the variants' warnings are printed, not only in run.json


def test_build_fmu_help_names_fmi_3():
    completed = cosim("build-fmu", "--help")
    assert completed.returncode == 0 and "FMI 3.0" in completed.stdout


def test_a_sweep_into_a_log_file_prints_progress_lines(tmp_path):
    """stderr not a terminal: a first line, a line every few seconds, a last line."""
    write(tmp_path / "base.yaml", base_scenario(duration=0.5))
    study = write(tmp_path / "study.yaml", {"name": "logged", "base": "base.yaml",
                                            "axes": {"noise.seed": [1, 2, 3]}})
    completed = cosim("sweep", study, "--out", tmp_path / "out", "--workers", "0")
    assert completed.returncode == 0, completed.stderr
    lines = completed.stderr.splitlines()
    assert lines[0] == "logged: 3 runs to go"
    assert any(re.fullmatch(r"logged: 3/3 runs, +\d+\.\d s left", line) for line in lines), lines
    assert "\r" not in completed.stderr


def test_duplicate_axis_values_and_cases_are_errors_at_their_key(tmp_path):
    write(tmp_path / "base.yaml", base_scenario(duration=0.5))
    for name, spec, key in (
            ("axis", {"axes": {"noise.seed": [1, 2, 1]}}, "axes.noise.seed: the value 1 is given twice"),
            ("case", {"axes": {"noise.seed": [1, 2]}, "cases": [{"noise.seed": 2}]}, "cases[0]: this case is given twice"),
    ):
        study = write(tmp_path / f"{name}.yaml", {"name": name, "base": "base.yaml", **spec})
        completed = cosim("sweep", study, "--out", tmp_path / name, "--workers", "0")
        assert completed.returncode == 2 and key in completed.stderr, completed.stderr


@pytest.mark.heavy
def test_without_the_modelica_extra_the_estimator_still_exports_and_build_fmu_says_what_it_needs(tmp_path):
    """An installation without rumoca and sympy (the wheel without its modelica extra)."""
    import subprocess
    import sys

    from conftest import ROOT

    def without_extra(*args):
        code = ("import sys; sys.modules['sympy'] = None; sys.modules['rumoca'] = None; "
                "from cosim.cli import main; sys.exit(main(sys.argv[1:]))")
        return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                              cwd=tmp_path)

    exported = without_extra("export-estimator", ROOT / "scenarios" / "identify.yaml", "--output", tmp_path / "e.fmu")
    assert exported.returncode == 0 and (tmp_path / "e.fmu").is_file(), exported.stderr
    build = without_extra("build-fmu", "--model", "TwoMassDrive.Plant", "--modelica-path", ROOT / "modelica",
                          "--output", tmp_path / "p.fmu")
    assert build.returncode == 2 and build.stderr.count("\n") == 1, build.stderr
    assert "modelica extra" in build.stderr and "pip install" in build.stderr
