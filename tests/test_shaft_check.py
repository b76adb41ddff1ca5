"""The shaft check (estimators.ShaftCheck, cosim.run.trust): identifying T2 alone, copies of the
estimator on a Tc 25 % lower and higher say whether the data rule out a wrong shaft."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from calibration import INITIAL_T2, judged_online
from conftest import ROOT
from estimators import MNEKF, ChangeDetection, FilterConfig, ShaftCheck, measurement_noise_variance
from estimators.side_by_side import LEAD
from scenario_support import cosim, write
from synthetic import T2N, TC, drive


def template(measured: np.ndarray):
    """The template's MNEKF on a shaft (a function of Tc), R read off the measurement."""
    R = measurement_noise_variance(measured)
    return lambda Tc: MNEKF(FilterConfig(R=R, Tc=Tc), [f * T2N for f in INITIAL_T2], changes=ChangeDetection())


def recorded(profile: str, true_Tc: float, seed: int):
    data, measured = drive(2.0 * T2N, 8.0, 1e-3, seed, "state", profile, true_Tc)
    return data.time, data.me, measured


def test_the_copies_change_nothing_of_what_is_published():
    """The checked estimator's columns, stepped row by row and sample by sample, are the given
    shaft's estimator's alone, bit for bit."""
    time, me, measured = recorded("trapezoid", TC, 3)
    alone = judged_online(template(measured)(TC), time, me, measured)
    checked = ShaftCheck(template(measured), TC)
    assert np.array_equal(judged_online(checked, time, me, measured).recorded, alone.recorded)
    stepped = ShaftCheck(template(measured), TC)
    T2 = [stepped.step(u, y).T2 for u, y in zip(me[:400], measured[:400])]
    assert np.array_equal(T2, alone.recorded[:400, alone.column["MNEKF.T2"]])


@pytest.mark.parametrize("profile", ["reversals", "trapezoid"])
@pytest.mark.parametrize("factor", [0.72, 1.28])
def test_a_wrong_shaft_is_never_trusted(profile, factor):
    """With the drive's shaft 28 % stiffer or softer than the filters', on brisk and gentle
    speed changes alike, the copy on the shaft nearer the drive's leads or is not ruled out,
    and the run says so and is not trusted; the copies' figures are in the verdict."""
    time, me, measured = recorded(profile, TC * factor, 11)
    run = judged_online(ShaftCheck(template(measured), TC), time, me, measured)
    check = run.verdict.estimates["MNEKF"]["shaft_check"]
    nearer = check["copies"][0 if factor < 1 else 1]
    assert nearer["behind"] < LEAD
    found = [w for w in run.verdict.warnings if "rests on the Tc given" in w]
    assert len(found) == 1 and ("stiffer" if factor < 1 else "softer") in found[0], run.verdict.warnings


def test_on_brisk_speed_changes_the_data_rule_a_wrong_shaft_out():
    """With the filters' shaft the drive's, reversals under load steps make the shaft ring: both
    copies end more than LEAD behind, and the run is trusted."""
    time, me, measured = recorded("reversals", TC, 5)
    run = judged_online(ShaftCheck(template(measured), TC), time, me, measured)
    assert all(c["ruled_out"] for c in run.verdict.estimates["MNEKF"]["shaft_check"]["copies"])
    assert not run.verdict.warnings


def test_a_run_says_what_the_shaft_check_found(tmp_path):
    """``cosim run`` checks the shaft of an estimator of T2 alone (run.json, the summary line),
    not where it identifies Tc or ``filter.Tc_tolerance: 0``; a tolerance outside [0, 1) is an
    error at its key."""
    spec = yaml.safe_load((ROOT / "scenarios" / "identify.yaml").read_text())
    for part in (spec["plant"], *spec.get("components", [])):  # the FMUs where the template finds them
        part["fmu"] = str((ROOT / "scenarios" / part["fmu"]).resolve())
    completed = cosim("run", write(tmp_path / "a.yaml", spec), "--out", tmp_path / "a", "--no-figures")
    assert completed.returncode == 0, completed.stderr
    assert "a Tc 25 % off ruled out by the data" in completed.stdout
    status = json.loads((tmp_path / "a" / "run.json").read_text())
    copies = status["identification"]["T2"]["MNEKF"]["shaft_check"]["copies"]
    assert [c["Tc"] for c in copies] == pytest.approx([0.75 * 0.0026, 1.25 * 0.0026])
    report = (tmp_path / "a" / "report.html").read_text()
    assert "<th>given shaft</th>" in report and "Tc 0.0026 s given; on 0.00195 s T2" in report
    for name, change in (("b", {"identify": ["T2", "Tc"]}), ("c", {"filter": {"Tc_tolerance": 0}})):
        other = dict(spec, estimators=[dict(spec["estimators"][0], **change)])
        completed = cosim("run", write(tmp_path / f"{name}.yaml", other), "--out", tmp_path / name, "--no-figures")
        assert completed.returncode == 0, completed.stderr
        assert "shaft_check" not in (tmp_path / name / "run.json").read_text()
        assert "ruled out by the data" not in completed.stdout
    bad = dict(spec, estimators=[dict(spec["estimators"][0], filter={"Tc_tolerance": 1.0})])
    completed = cosim("check", write(tmp_path / "bad.yaml", bad))
    assert completed.returncode == 2 and "Tc_tolerance" in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1, completed.stderr
