"""`cosim sweep` on a real Dask cluster (acceptance 1-4 of the studies issue)."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import ROOT
from cosim.studies.sweep import run_sweep
from scenario_support import base_scenario, cosim, write
import tiers

dask_distributed = pytest.importorskip("dask.distributed")


@pytest.fixture
def study(tmp_path):
    base = base_scenario(duration=1.0)
    base["estimators"] = [{"name": "MNEKF", "type": "MNEKF", "initial_T2": ["6.5 T2N", "0.5 T2N"],
                           "filter": {"discretisation": "zoh", "R": 0.1, "P0": [1, 1, 1, 1, 0.003]}}]
    write(tmp_path / "base.yaml", base)
    spec = {
        "name": "small",
        "base": "base.yaml",
        "axes": {
            "plant.parameters.T2": ["1 T2N", "3 T2N", "-1 T2N"],
            "estimators[0].initial_T2": [["6.5 T2N", "0.5 T2N"], ["6.5 T2N", "3.5 T2N", "0.5 T2N"]],
        },
    }
    return write(tmp_path / "study.yaml", spec)


def read(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.heavy
def test_local_cluster_results_equal_the_serial_run_bit_for_bit(tmp_path, study):
    with dask_distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None) as cluster:
        distributed = run_sweep(study, out=tmp_path / "dask", scheduler=cluster.scheduler_address)
    serial = run_sweep(study, out=tmp_path / "serial", workers=0)
    assert distributed.path == serial.path == "replay"
    assert (tmp_path / "dask" / "sweep.csv").read_bytes() == (tmp_path / "serial" / "sweep.csv").read_bytes()
    rows = read(tmp_path / "serial" / "sweep.csv")
    assert len(rows) == 6
    assert rows[0]["MNEKF.T2"] and rows[0]["MNEKF.NEKF2.w1"] and rows[1]["MNEKF.NEKF3.T2"]


def test_a_failing_case_is_a_row_with_its_error_and_the_others_complete(tmp_path, study):
    result = run_sweep(study, out=tmp_path / "out", workers=0)
    rows = read(result.results)
    failed = [r for r in rows if r["status"] == "error"]
    assert len(failed) == 2 and result.failed == 2
    assert all(r["plant.parameters.T2"] == "-1 T2N" for r in failed)
    assert "plant.parameters.T2: expected a time constant > 0" in failed[0]["error"]
    assert all(r["MNEKF.T2"] for r in rows if r["status"] == "ok")
    completed = cosim("sweep", study, "--out", tmp_path / "cli", "--workers", "0")
    assert completed.returncode == 1 and "6 cases" in completed.stdout and "2 failed" in completed.stdout
    assert "Traceback" not in completed.stderr


def test_settings_replayed_together_in_one_task_give_the_same_rows_and_a_failing_one_fails_alone(tmp_path,
                                                                                                 monkeypatch):
    """Replays of several estimator settings on the same trajectories go to one task (the
    claims map's thousand settings would otherwise be a thousand tasks): the rows are those
    of one setting a task, byte for byte; a setting whose filter diverges (P0 of 1e300: not
    positive definite after its first update) makes its own cases error rows, saying so, and
    the settings beside it in its task complete."""
    import cosim.studies.sweep as sweep

    base = base_scenario(duration=1.0)
    base["estimators"] = [{"name": "MNEKF", "type": "MNEKF", "initial_T2": ["6.5 T2N", "0.5 T2N"],
                           "filter": {"discretisation": "zoh", "R": 1e-6}}]
    write(tmp_path / "base.yaml", base)
    study = write(tmp_path / "study.yaml", {"name": "grouped", "base": "base.yaml", "axes": {
        "plant.parameters.T2": ["1 T2N", "3 T2N"],
        "estimators[0].filter.P0": [[1, 1, 1, 1, 0.003], [1e300] * 5, [1, 1, 1, 1, 0.01], [2, 2, 2, 2, 0.003],
                                    [1, 1, 1, 1, 0.001]]}})
    monkeypatch.setattr(sweep, "SETTINGS_PER_TASK", 1)
    alone = run_sweep(study, out=tmp_path / "alone", workers=0)
    monkeypatch.setattr(sweep, "SETTINGS_PER_TASK", 8)
    together = run_sweep(study, out=tmp_path / "together", workers=0)
    assert "5 batched passes (5 tasks)" in alone.detail and "5 batched passes (1 tasks)" in together.detail
    assert (tmp_path / "alone" / "sweep.csv").read_bytes() == (tmp_path / "together" / "sweep.csv").read_bytes()
    rows = read(together.results)
    failed = [r for r in rows if r["status"] == "error"]
    assert together.failed == 2 and all("1e+300" in r["estimators[0].filter.P0"] for r in failed), failed
    assert all(r["error"].startswith("estimator: ") and "diverged" in r["error"] for r in failed), failed
    assert all(r["MNEKF.T2"] for r in rows if r["status"] == "ok") and len(rows) == 10


def test_replay_tasks_are_sized_from_the_cluster_and_the_work():
    """The replays of a wave go to tasks of about sweep.MIN_TASK_SECONDS of estimated work (runs
    x samples x members x SECONDS_PER_REPLAYED_FILTER_SAMPLE), at most SETTINGS_PER_TASK
    settings: fewer settings where the wave would not give every worker a task, more where it
    gives each more than TASKS_PER_WORKER; every chunk of runs in exactly one task, in order."""
    import cosim.studies.sweep as sweep

    def wave(settings, trajectories, samples, members):
        return {(f"setting{k}", 0.005, 0.203, samples, members): [(n, (k, n)) for n in range(trajectories)]
                for k in range(settings)}

    def check(batches, workers):
        tasks = sweep._replay_tasks(batches, workers)
        assert [spec for _, group in tasks for spec, _ in group] == [spec for spec, *_ in batches]
        assert all(len(group) <= sweep.SETTINGS_PER_TASK for _, group in tasks)
        assert all(cases == [(int(spec[7:]), n) for n in where[2]] for where, group in tasks for spec, cases in group)
        return [len(group) for _, group in tasks]

    # the claims map's wave: 336 settings on 64 trajectories of 2400 samples, 4 members
    chunk = 64 * 2400 * 4 * sweep.SECONDS_PER_REPLAYED_FILTER_SAMPLE
    batches = wave(336, 64, 2400, 4)
    work = 336 * chunk
    assert check(batches, 2) == [sweep.SETTINGS_PER_TASK] * (336 // sweep.SETTINGS_PER_TASK)  # long tasks already
    assert check(batches, 0) == check(batches, 1) == check(batches, 2)  # no worker known: as one
    many = 100  # the wave's work shared over 100 workers is less than MIN_TASK_SECONDS each
    assert work / many < sweep.MIN_TASK_SECONDS
    per_task = check(batches, many)
    assert all((k - 1) * chunk < work / many <= k * chunk for k in per_task[:-1])
    assert many * 0.8 <= len(per_task) <= many
    assert check(batches, 100_000) == [1] * 336  # one setting a task at most
    # a small wave (the extended sweep's: 5 settings on 25 trajectories of 1200 samples, 3
    # members): a task for each of two workers, where one long enough would leave one idle
    assert 5 * 25 * 1200 * 3 * sweep.SECONDS_PER_REPLAYED_FILTER_SAMPLE < sweep.MIN_TASK_SECONDS
    assert check(wave(5, 25, 1200, 3), 2) == [3, 2] and check(wave(5, 25, 1200, 3), 1) == [5]
    # chunks on other trajectories never share a task
    two = {**wave(3, 64, 2400, 4), **{(f"setting{k}", 0.005, 0.203, 2400, 4): [(n, (k, n)) for n in range(64, 100)]
                                      for k in range(3, 6)}}
    assert check(two, 1) == [3, 3]


def test_waves_grow_with_a_large_cluster_for_its_simulations_to_keep_every_worker_busy():
    import numpy as np

    import cosim.studies.sweep as sweep

    assert [sweep.wave_bounds(w) for w in (0, 1, 2, 32)] == [(64, 4096)] * 4
    assert sweep.wave_bounds(100) == (200, 12800) and sweep.wave_bounds(10**5) == (1024, 65536)
    numbers = np.repeat(np.arange(300), 2)  # 300 trajectories of two cases each
    waves = list(sweep._waves(numbers, np.arange(600), sweep.wave_bounds(100)))
    assert [len(wave) for wave in waves] == [200, 100]
    assert [len(wave) for wave in sweep._waves(numbers, np.arange(600), sweep.wave_bounds(2))] == [64] * 4 + [44]
    assert [case for wave in waves for piece in wave for case in piece.unchecked] == list(range(600))


def test_a_run_that_diverges_in_a_batch_fails_alone_and_its_partners_keep_their_numbers(tmp_path):
    """A batched replay stops at the first filter that fails; the batch is then replayed run
    by run: the run whose measured speed is NaN from 0.5 s is the error, naming the filter and
    the sample, the two beside it give the numbers of their replay alone."""
    import json

    import numpy as np

    from cosim.scenario import load_scenario
    from cosim.studies.sweep import replay_estimators, replayed_columns, simulate_trajectory

    base = base_scenario(duration=1.0)
    base["estimators"] = [{"name": "MNEKF", "type": "MNEKF", "initial_T2": ["6.5 T2N", "0.5 T2N"],
                           "filter": {"discretisation": "zoh", "R": 1e-6}}]
    base_file = write(tmp_path / "base.yaml", base)
    scenario, _ = load_scenario(base_file)
    spec = scenario.estimators[0]
    spec_json = json.dumps(spec.model_dump(mode="json", by_alias=True), sort_keys=True)
    good = simulate_trajectory(str(base_file), {}, replayed_columns([spec]))
    bad = dict(good)
    for name in (spec.inputs.y, f"{spec.inputs.y}_measured"):
        if name in bad:
            bad[name] = np.where(np.arange(len(bad[name])) >= 100, np.nan, bad[name])

    def replay(trajectories):
        return replay_estimators([spec_json], scenario.step, scenario.T2N, str(tmp_path), trajectories)[0]

    (first_ok, first), (bad_ok, message), (third_ok, third) = replay([good, bad, good])
    assert first_ok and third_ok and not bad_ok
    assert first == third == replay([good])[0][1]
    assert "MNEKF.NEKF1 diverged at sample 100" in message and "[run" not in message, message


def test_interrupted_study_resumes_with_only_the_missing_runs(tmp_path, study):
    full = run_sweep(study, out=tmp_path / "full", workers=0)
    first = run_sweep(study, out=tmp_path / "resumed", workers=0, limit=2)
    assert first.executed == 2 and len(read(first.results)) == 2
    second = run_sweep(study, out=tmp_path / "resumed", workers=0)
    assert second.skipped == 2 and second.executed == 4
    assert (tmp_path / "resumed" / "sweep.csv").read_bytes() == full.results.read_bytes()
    third = run_sweep(study, out=tmp_path / "resumed", workers=0)
    assert third.executed == 2  # only the failing cases are tried again


def test_replay_and_full_cosimulation_give_identical_metrics(tmp_path, study):
    replay = run_sweep(study, out=tmp_path / "replay", workers=0)
    spec = yaml.safe_load(study.read_text())
    spec["outputs"] = {"timeseries": True}
    cosim_study = write(study.parent / "study_cosim.yaml", spec)
    full = run_sweep(cosim_study, out=tmp_path / "cosim", workers=0)
    assert replay.path == "replay" and full.path == "cosim"
    a, b = read(replay.results), read(full.results)
    metric_columns = [c for c in a[0] if c.startswith("MNEKF")]
    for row_a, row_b in zip(a, b):
        assert row_a["status"] == row_b["status"]
        for column in metric_columns:
            assert row_a[column] == row_b[column], column
    assert (tmp_path / "cosim" / "case00000" / "timeseries.csv").exists()


def test_design_recommends_from_a_sweep(tmp_path):
    """`cosim design` on a small sweep over [1, 5] T2N: the table, the choice and its reason."""
    completed = cosim("design", "--interval", "1", "5", "--max-error", "10", "--max-filters", "3",
                      "--search-up-to", "4", "--grid", "3", "--workers", "0",
                      "--base", ROOT / "scenarios" / "test1.yaml", "--out", tmp_path / "design")
    assert completed.returncode == 0, completed.stderr
    assert "recommended: n = 2" in completed.stdout  # every n meets a loose requirement: the smallest wins
    summary = json.loads((tmp_path / "design" / "design.json").read_text())
    assert [o["n"] for o in summary["options"]] == [2, 3, 4]
    assert [o["within_budget"] for o in summary["options"]] == [True, True, False]
    assert summary["options"][1]["initial"] == [5.0, 3.0, 1.0]
    assert (tmp_path / "design" / "design.png").exists()
    strict = cosim("design", "--interval", "1", "5", "--max-error", "1e-6", "--max-filters", "3",
                   "--sweep", tmp_path / "design" / "sweep.csv", "--base", ROOT / "scenarios" / "test1.yaml",
                   "--out", tmp_path / "strict")
    assert strict.returncode == 1  # the most accurate affordable n is shown, but the requirement is not met
    assert "no n reaches mean ΔT2 <= 1e-06 within the budget" in strict.stdout
    # a sweep over another interval would answer another question: refused
    other = cosim("design", "--interval", "0.5", "6.5", "--max-error", "10", "--sweep", tmp_path / "design" / "sweep.csv",
                  "--base", ROOT / "scenarios" / "test1.yaml", "--out", tmp_path / "other")
    assert other.returncode == 2 and "run the design without --sweep" in other.stderr, other.stderr
    not_csv = tmp_path / "not.csv"
    not_csv.write_bytes(b"\x00\xff garbage")
    wrong = cosim("design", "--interval", "1", "5", "--max-error", "10", "--sweep", not_csv,
                  "--base", ROOT / "scenarios" / "test1.yaml", "--out", tmp_path / "wrong")
    assert wrong.returncode == 2 and "Traceback" not in wrong.stderr, wrong.stderr


def test_a_ledger_with_other_columns_is_kept_aside_never_deleted(tmp_path, study):
    first = run_sweep(study, out=tmp_path / "out", workers=0)
    old = first.results.read_bytes()
    spec = yaml.safe_load(study.read_text())
    spec["axes"]["noise.seed"] = [1, 2]  # another axis: another header
    write(study, spec)
    second = run_sweep(study, out=tmp_path / "out", workers=0)
    assert (tmp_path / "out" / "sweep.csv.previous-1").read_bytes() == old
    assert "kept aside as sweep.csv.previous-1" in second.detail and second.skipped == 0


def test_a_row_cut_short_is_dropped_and_its_case_runs_again(tmp_path, study):
    full = run_sweep(study, out=tmp_path / "full", workers=0)
    run_sweep(study, out=tmp_path / "cut", workers=0, limit=3)
    ledger = tmp_path / "cut" / "sweep.csv"
    text = ledger.read_text()
    ledger.write_text(text[: len(text) - 40])  # killed while writing the last row
    resumed = run_sweep(study, out=tmp_path / "cut", workers=0)
    assert "cut short" in resumed.detail and resumed.skipped == 2
    assert ledger.read_bytes() == full.results.read_bytes()


def test_bad_worker_and_limit_counts_are_one_line_errors(tmp_path, study):
    for option, value in (("--workers", "-1"), ("--limit", "-5"), ("--limit", "0"), ("--workers", "two")):
        completed = cosim("sweep", study, "--out", tmp_path / "x", option, value)
        assert completed.returncode == 2 and "Traceback" not in completed.stderr, completed.stderr
        assert option in completed.stderr


def test_a_limited_extended_sweep_marks_its_claims_partial(tmp_path):
    from conftest import ROOT
    import html
    import json

    completed = cosim("sweep", ROOT / "scenarios" / "extended.yaml", "--out", tmp_path / "ext", "--limit", "30",
                      "--workers", "0")
    assert "PARTIAL: 30 of 125 cases" in completed.stdout
    claims = json.loads((tmp_path / "ext" / "claims.json").read_text())
    assert claims["partial"] is True and claims["cases_finished"] == 30 and claims["cases"] == 125
    page = (tmp_path / "ext" / "report.html").read_text()  # the study's page says the same
    assert "PARTIAL: 30 of 125 cases finished" in page
    assert all(html.escape(claim["claim"]) in page for claim in claims["claims"])
    assert page.count('src="data:image/png;base64,') == 1  # Figure 5, embedded


def test_a_plant_failing_on_a_worker_is_rows_with_its_error(tmp_path):
    """The replay path keeps each trajectory on the worker that simulated it; a plant that
    fails there (the FMU refuses a shaft time constant below its minimum) is a row with the
    FMU's message, on the cluster as in this process."""
    base = base_scenario(duration=1.0)
    base["estimators"] = [{"name": "MNEKF", "type": "MNEKF", "initial_T2": ["6.5 T2N", "0.5 T2N"]}]
    write(tmp_path / "base.yaml", base)
    study = write(tmp_path / "study.yaml", {"name": "refused", "base": "base.yaml",
                                            "axes": {"plant.parameters.Tc": [0.0026, 1.0e-9, 0.003]}})
    with dask_distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None) as cluster:
        distributed = run_sweep(study, out=tmp_path / "dask", scheduler=cluster.scheduler_address)
    serial = run_sweep(study, out=tmp_path / "serial", workers=0)
    for result in (distributed, serial):
        rows = read(result.results)
        assert result.failed == 1 and [r["status"] for r in rows] == ["ok", "error", "ok"]
        assert rows[1]["error"].startswith("plant: ") and "setting parameters failed" in rows[1]["error"]
    assert (tmp_path / "dask" / "sweep.csv").read_bytes() == (tmp_path / "serial" / "sweep.csv").read_bytes()


def test_malformed_rows_of_the_ledger_are_dropped_kept_aside_and_run_again(tmp_path, study):
    full = run_sweep(study, out=tmp_path / "full", workers=0)
    text = full.results.read_text()
    first_row = text.splitlines()[1]
    for what, extra in (("garbage", "\x00garbage,,,\n"), ("an extra field", first_row + ",extra\n")):
        out = tmp_path / what.replace(" ", "_")
        out.mkdir()
        edited = text.replace(first_row + "\n", "") + extra  # the first case's good row replaced by a bad one
        (out / "sweep.csv").write_text(edited)
        resumed = run_sweep(study, out=out, workers=0)
        assert "1 malformed rows of sweep.csv dropped" in resumed.detail, (what, resumed.detail)
        assert (out / "sweep.csv.previous-1").read_text() == edited  # nothing is lost
        failed = sum(r["status"] != "ok" for r in read(full.results))  # failed cases always run again
        assert resumed.executed == 1 + failed and resumed.skipped == len(text.splitlines()) - 2 - failed
        assert (out / "sweep.csv").read_bytes() == full.results.read_bytes()


def test_a_request_for_more_workers_than_the_machine_holds_is_capped_with_a_warning():
    import os

    from cosim.studies.sweep import MEMORY_PER_WORKER, WORKERS_PER_CORE, worker_count

    with pytest.warns(UserWarning, match=r"--workers 100000: capped at \d+"):
        count = worker_count(100_000)
    assert 1 <= count <= WORKERS_PER_CORE * os.cpu_count()
    available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert count <= max(1, available // MEMORY_PER_WORKER)
    assert worker_count(None) == os.cpu_count() and worker_count(1) == 1


@pytest.mark.parametrize("signum", tiers.axis([signal.SIGTERM, signal.SIGINT], default=[signal.SIGTERM]),
                         ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_a_serial_sweep_on_the_cosimulation_path(tmp_path, signum):
    """Not one case marked failed and the rest run on: the sweep stops, the finished cases
    stay in the ledger, a rerun continues."""
    base = base_scenario(duration=600.0)  # seconds of work a case: the second is still running when signalled
    write(tmp_path / "base.yaml", base)
    study = write(tmp_path / "study.yaml", {"name": "long", "base": "base.yaml", "outputs": {"timeseries": True},
                                            "axes": {"noise.seed": [1, 2, 3]}})
    # as from a terminal: a shell's background job (a CI runner's, say) ignores SIGINT, and so
    # would the sweep, which inherits it
    process = subprocess.Popen([sys.executable, "-m", "cosim.cli", "sweep", str(study), "--out", str(tmp_path / "out"),
                                "--workers", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not (tmp_path / "out" / "case00001.lock").exists():  # the first case done, the second running
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.05)
    time.sleep(0.5)
    process.send_signal(signum)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 130 and "interrupted" in stderr, (process.returncode, stderr)
    rows = read(tmp_path / "out" / "sweep.csv")
    assert [(r["case"], r["status"]) for r in rows] == [("0", "ok")], rows  # the interrupted case is no failure


@pytest.mark.parametrize("axes, expected", [
    ({"noise.seed": {"from": 1, "to": 3000, "count": 3000}, "plant.parameters.T2": {"from": 0.1, "to": 1, "count": 1000}},
     "axes: the study makes 3,000,000 cases (3,000 × 1,000); at most 2,000,000 in one study"),
    ({"plant.parameters.T2": {"from": 0.1, "to": 1, "step": 1e-12}},
     "axes.plant.parameters.T2: the step makes more than 2,000,000 values"),
], ids=["a product of two long axes", "a step too fine"])
def test_a_study_too_large_is_refused_before_a_case_is_made(tmp_path, axes, expected):
    """Counted from the axes' sizes, not by making the cases (10^6 of them filled 8.8 GB)."""
    write(tmp_path / "base.yaml", base_scenario())
    study = write(tmp_path / "study.yaml", {"name": "big", "base": "base.yaml", "axes": axes})
    completed = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", str(study), "--limit", "1", "--out",
                                str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    message = completed.stderr.strip()
    assert completed.returncode == 2 and len(message.splitlines()) == 1 and expected in message, message
    assert not (tmp_path / "out").exists()


# The client's resident memory a study of 10^6 cases may take when it starts (the studies
# issue's acceptance 1): the interpreter with numpy, pydantic and fmpy is about 120 MiB of it.
CLIENT_MEMORY_MIB = 500


@pytest.mark.heavy
def test_a_study_of_a_million_cases_starts_and_resumes_with_a_small_client(tmp_path):
    """No case is made before its turn: planned, started and resumed with --limit, the client
    stays under the memory asked (its peak resident memory, Linux's VmHWM), and the rows are
    the study's first cases in order."""
    write(tmp_path / "base.yaml", base_scenario(duration=0.2))
    study = write(tmp_path / "study.yaml", {"name": "million", "base": "base.yaml", "axes": {
        "noise.seed": list(range(1, 1001)), "plant.parameters.T2": {"from": 0.5, "to": 6.5, "count": 1000, "unit": "T2N"}}})
    # the peak of the process's own memory: VmHWM, the high-water mark of its address space
    # (getrusage's ru_maxrss would count the memory of the parent it was forked from)
    measured = ("import runpy, sys\n"
                "sys.argv = ['cosim', *sys.argv[1:]]\n"
                "try:\n    runpy.run_module('cosim.cli', run_name='__main__')\n"
                "finally:\n    print([line for line in open('/proc/self/status') if line.startswith('VmHWM')][0],"
                " file=sys.stderr)\n")
    for run in range(2):
        completed = subprocess.run([sys.executable, "-c", measured, "sweep", str(study), "--limit", "2", "--out",
                                    str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
        assert completed.returncode == 0, completed.stderr
        peak_mib = int(re.search(r"^VmHWM:\s+(\d+) kB$", completed.stderr, re.M)[1]) / 1024
        assert peak_mib <= CLIENT_MEMORY_MIB, (run, peak_mib)
        assert f"1000000 cases, {2 * run} already done, 2 run (0 failed)" in completed.stdout, completed.stdout
    from cosim.studies.ledger import read_results

    rows = read_results(tmp_path / "out")  # over 100,000 cases: Parquet parts
    assert not (tmp_path / "out" / "sweep.csv").exists()
    assert list(rows[["case", "status", "noise.seed", "plant.parameters.T2"]].itertuples(index=False, name=None)) == [
        (0, "ok", 1, "0.5 T2N"), (1, "ok", 1, "0.506006 T2N"), (2, "ok", 1, "0.512012 T2N"), (3, "ok", 1, "0.518018 T2N")]
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["cases"] == 10**6


def test_the_columns_come_from_a_valid_case_of_every_estimator_setting(tmp_path):
    """The ledger's columns are made before the cases: from the first valid case of each
    combination of the estimator axes, past plant values that fail (the first T2 here), not
    from a setting every case refuses (R = -1); an explicit case adds its own estimator."""
    base = base_scenario(duration=0.2)
    base["estimators"] = [{"name": "A", "type": "NEKF", "initial_T2": "2 T2N",
                           "filter": {"discretisation": "zoh", "R": 0.1}}]
    write(tmp_path / "base.yaml", base)
    study = write(tmp_path / "study.yaml", {"name": "labels", "base": "base.yaml", "axes": {
        "estimators[0].name": ["A", "B", "D"], "plant.parameters.T2": ["-1 T2N", "1 T2N"],
        "estimators[0].filter.R": [0.1, -1]}, "cases": [{"estimators[0].name": "C"}]})
    result = run_sweep(study, out=tmp_path / "out", workers=0)
    with open(result.results, newline="") as handle:
        columns = next(csv.reader(handle))
    assert [c for c in columns if c.endswith(".T2") and "." not in c[:-3]] == ["A.T2", "B.T2", "D.T2", "C.T2"]
    rows = read(result.results)
    ok = [(r["estimators[0].name"], r["plant.parameters.T2"], r["estimators[0].filter.R"]) for r in rows
          if r["status"] == "ok"]
    assert ok == [("A", "1 T2N", "0.1"), ("B", "1 T2N", "0.1"), ("D", "1 T2N", "0.1"), ("C", "", "")], ok
    assert all(r[f"{name}.T2"] for r in rows if r["status"] == "ok" for name in [r["estimators[0].name"] or "C"])
    assert result.failed == 9 and len(rows) == 13


@pytest.mark.heavy
def test_waves_that_split_a_trajectory_give_the_rows_of_whole_ones_on_a_cluster(tmp_path, study, monkeypatch):
    """A trajectory with more cases than a wave holds (sweep.WAVE_CASES) is replayed over
    several waves, simulated once; with one case a wave, on a 2-worker cluster, the rows are
    the serial run's with its default waves, byte for byte."""
    import cosim.studies.sweep as sweep

    whole = run_sweep(study, out=tmp_path / "whole", workers=0)
    monkeypatch.setattr(sweep, "WAVE_CASES", 1)
    split = run_sweep(study, out=tmp_path / "split", workers=2)
    assert "2 plant trajectories simulated once" in whole.detail and "2 plant trajectories simulated once" in split.detail
    assert split.results.read_bytes() == whole.results.read_bytes()
    assert not (tmp_path / "split" / sweep.TRAJECTORY_FOLDER).exists()


@pytest.mark.heavy
def test_cosimulations_submitted_a_few_at_a_time_give_the_serial_rows(tmp_path, study, monkeypatch):
    """The co-simulation path submits cases as places free up (sweep.COSIM_WINDOW): with one
    at a time on a 2-worker cluster, the rows are the serial run's, byte for byte."""
    import cosim.studies.sweep as sweep

    spec = yaml.safe_load(study.read_text())
    spec["outputs"] = {"timeseries": True}
    cosim_study = write(study.parent / "study_cosim.yaml", spec)
    serial = run_sweep(cosim_study, out=tmp_path / "serial", workers=0)
    monkeypatch.setattr(sweep, "COSIM_WINDOW", 1)
    windowed = run_sweep(cosim_study, out=tmp_path / "windowed", workers=2)
    assert serial.path == windowed.path == "cosim" and "4 full runs" in windowed.detail
    assert windowed.results.read_bytes() == serial.results.read_bytes()


def test_the_ledger_is_sorted_row_by_row_keeping_each_cases_latest_row(tmp_path):
    """The ledger's last rewrite reads its rows again where they lie: errors on several lines
    and with quotes survive, the rows come in case order, a case's ok row wins over its
    earlier error."""
    from cosim.progress import Progress
    from cosim.studies.ledger import Ledger
    from cosim.studies.study import Case

    columns = ["case", "case_id", "status", "path", "error", "x"]
    ledger = Ledger(tmp_path / "sweep.csv", columns, Progress(4, "t", False))
    cases = [Case(i, {"x": i}, f"{i:016x}") for i in range(3)]
    ledger.emit(cases[2], "error", "-", 'the "plant"\nfailed,\r\nhere')
    ledger.emit(cases[1], "error", "-", "first")
    ledger.emit(cases[0], "ok", "replay")
    ledger.emit(cases[1], "ok", "replay")
    ledger.close()
    assert [(r["case"], r["status"], r["error"]) for r in read(tmp_path / "sweep.csv")] == [
        ("0", "ok", ""), ("1", "ok", ""), ("2", "error", 'the "plant"\nfailed,\r\nhere')]


def test_a_ledger_whose_axis_was_reordered_finds_its_cases_where_they_went(tmp_path, study):
    """A case is its values: with an axis's values given in another order, the rows already
    there stand for the same cases at their new places, and none runs again."""
    run_sweep(study, out=tmp_path / "out", workers=0)
    spec = yaml.safe_load(study.read_text())
    spec["axes"]["plant.parameters.T2"].reverse()
    again = run_sweep(write(study, spec), out=tmp_path / "out", workers=0)
    assert (again.skipped, again.executed) == (4, 2)  # the failing cases only, as for any rerun


def test_a_study_whose_base_is_itself_or_another_study_is_one_line(tmp_path):
    """Not every case failing with 'base: not a key of this kind of item'."""
    itself = write(tmp_path / "itself.yaml", {"name": "itself", "base": "itself.yaml", "axes": {"noise.seed": [1, 2]}})
    write(tmp_path / "base.yaml", base_scenario())
    write(tmp_path / "inner.yaml", {"name": "inner", "base": "base.yaml", "axes": {"noise.seed": [1, 2]}})
    outer = write(tmp_path / "outer.yaml", {"name": "outer", "base": "inner.yaml", "axes": {"noise.seed": [3]}})
    for study, expected in ((itself, "base: expected the scenario the study runs, not the study's own file"),
                            (outer, "base: expected a scenario file, inner.yaml is a study")):
        completed = cosim("sweep", study, "--out", tmp_path / "out")
        message = completed.stderr.strip()
        assert completed.returncode == 2 and len(message.splitlines()) == 1 and expected in message, message
        assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("stage", ["simulating", "replaying"])
def test_a_sweep_interrupted_keeps_every_finished_wave_and_its_trajectories_and_resumes(tmp_path, monkeypatch,
                                                                                      stage):
    """On the replay path the trajectories go in waves (sweep.WAVE_TRAJECTORIES): an interruption
    in the second wave keeps the rows of the first and the trajectories of the second already
    simulated; the rerun simulates only those it had not, and ends with the rows of a run never
    interrupted, byte for byte, and no trajectory left in the sweep's folder."""
    import cosim.studies.sweep as sweep

    base = base_scenario(duration=0.1)
    write(tmp_path / "base.yaml", base)
    trajectories = sweep.WAVE_TRAJECTORIES + 6
    study = write(tmp_path / "study.yaml", {"name": "waves", "base": "base.yaml", "axes": {
        "plant.parameters.T2": {"from": 0.2, "to": 2.0, "count": trajectories}}})
    clean = run_sweep(study, out=tmp_path / "clean", workers=0)
    simulated, real_simulate, real_replay = [], sweep.simulate_trajectory, sweep.replay_estimators

    def simulate(*args, **kwargs):
        if stage == "simulating" and len(simulated) == sweep.WAVE_TRAJECTORIES + 3:
            raise KeyboardInterrupt
        simulated.append(args[1])
        return real_simulate(*args, **kwargs)

    def replay(*args, **kwargs):  # the second wave's replay is interrupted
        if stage == "replaying" and len(simulated) == trajectories:
            raise KeyboardInterrupt
        return real_replay(*args, **kwargs)

    monkeypatch.setattr(sweep, "simulate_trajectory", simulate)
    monkeypatch.setattr(sweep, "replay_estimators", replay)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(study, out=tmp_path / "out", workers=0)
    rows = read(tmp_path / "out" / "sweep.csv")
    assert len(rows) == sweep.WAVE_TRAJECTORIES and {r["status"] for r in rows} == {"ok"}
    kept = 3 if stage == "simulating" else 6
    assert len(list((tmp_path / "out" / sweep.TRAJECTORY_FOLDER).glob("*.npz"))) == kept
    simulated.clear()
    stage = "done"
    result = run_sweep(study, out=tmp_path / "out", workers=0)
    assert (result.skipped, result.executed, result.failed) == (sweep.WAVE_TRAJECTORIES, 6, 0)
    assert len(simulated) == 6 - kept and f"({kept} read back from an earlier run)" in result.detail
    assert (tmp_path / "out" / "sweep.csv").read_bytes() == clean.results.read_bytes()
    assert not (tmp_path / "out" / sweep.TRAJECTORY_FOLDER).exists()
    assert not (tmp_path / "clean" / sweep.TRAJECTORY_FOLDER).exists()


def test_a_limited_sweep_keeps_the_trajectories_its_rerun_needs(tmp_path):
    """Cases of one trajectory split by ``--limit``: its file stays for the rerun, which reads
    it back; a file the project did not write keeps the folder."""
    import cosim.studies.sweep as sweep

    base = base_scenario(duration=0.1)
    base["estimators"] = [{"name": "NEKF", "type": "NEKF", "filter": {"discretisation": "zoh", "R": 0.1}}]
    write(tmp_path / "base.yaml", base)
    study = write(tmp_path / "study.yaml", {"name": "split", "base": "base.yaml", "axes": {
        "estimators[0].initial_T2": ["1 T2N", "2 T2N", "3 T2N"]}})
    first = run_sweep(study, out=tmp_path / "out", workers=0, limit=2)
    cache = tmp_path / "out" / sweep.TRAJECTORY_FOLDER
    assert first.executed == 2 and len(list(cache.glob("*.npz"))) == 1
    (cache / "notes.txt").write_text("mine")
    second = run_sweep(study, out=tmp_path / "out", workers=0)
    assert second.executed == 1 and "(1 read back from an earlier run)" in second.detail
    assert [p.name for p in cache.iterdir()] == ["notes.txt"]


def docs_block(marker: str) -> str:
    """The fenced block after ``<!-- cluster: MARKER -->`` in docs/studies.md."""
    text = (ROOT / "docs" / "studies.md").read_text()
    match = re.search(rf"<!-- cluster: {marker} -->\s*```\w*\n(.*?)```", text, re.S)
    assert match, marker
    return match[1]


@pytest.mark.heavy
def test_the_docs_cluster_commands_run_as_written_and_give_the_serial_results(tmp_path):
    """docs/studies.md, "On a cluster": its Dask configuration and its three commands, on one
    machine: the sweep's results byte for byte those of a serial run, and the workers started
    without MALLOC_TRIM_THRESHOLD_."""
    from distributed import Client

    shared = tmp_path / "shared"
    shared.mkdir()
    write(shared / "base.yaml", base_scenario(duration=1.0))
    study = {"name": "cluster", "base": "base.yaml", "axes": {"plant.parameters.T2": [0.3, 0.6, 0.9],
                                                              "estimators[0].gamma": [5e4, 1e5]}}
    write(shared / "study.yaml", study)
    config = tmp_path / "dask-config"
    config.mkdir()
    (config / "distributed.yaml").write_text(docs_block("dask configuration"))
    # a shell's environment: a LocalCluster of another test in this process set Dask's defaults
    # into os.environ (its nanny does, before it spawns), which a worker would inherit
    shell = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    env = dict(shell, SHARED=str(shared), DASK_CONFIG=str(config),
               PATH=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    lines = [line.split("#")[0].strip() for line in docs_block("by hand").splitlines() if line.strip()]
    assert len(lines) == 3 and lines[0].endswith("&") and lines[1].endswith("&")
    started = []
    try:
        for line in lines[:2]:  # each in a session of its own, ended with its processes
            started.append(subprocess.Popen(["bash", "-c", "exec " + line.rstrip("&").strip()], env=env,
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                            start_new_session=True))
            deadline = time.monotonic() + 60
            while line is lines[0] and not (shared / "scheduler.json").exists():
                assert time.monotonic() < deadline and started[0].poll() is None
                time.sleep(0.1)
        time.sleep(0.5)  # the file written, then read whole
        with Client(scheduler_file=str(shared / "scheduler.json"), timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            environ = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
        assert list(environ.values()) == [None, None], environ
        completed = subprocess.run(["bash", "-c", lines[2]], env=env, capture_output=True, text=True, timeout=600)
    finally:
        for process in started:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert completed.returncode == 0 and "Traceback" not in completed.stderr, completed.stderr
    assert "Dask scheduler" in json.loads((shared / "out" / "sweep.json").read_text())["how"]
    run_sweep(shared / "study.yaml", out=tmp_path / "serial", workers=0)
    assert (shared / "out" / "sweep.csv").read_bytes() == (tmp_path / "serial" / "sweep.csv").read_bytes()


def test_a_case_whose_folder_another_process_writes_gets_no_row_and_the_rerun_runs_it(tmp_path):
    """The workers of an earlier sweep can outlive its scheduler and still write their case
    folders: such a case is not this sweep's failure and not done. Here a live process (a
    sleep) holds case 1's lock."""
    write(tmp_path / "base.yaml", base_scenario(duration=0.2))
    study = write(tmp_path / "study.yaml", {"name": "busy", "base": "base.yaml", "outputs": {"timeseries": True},
                                            "axes": {"noise.seed": [1, 2, 3]}})
    cases = tmp_path / "out"  # where the cases' folders go (case00000 ...)
    cases.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        (cases / "case00001.lock").write_text(str(holder.pid))
        completed = cosim("sweep", study, "--out", tmp_path / "out", "--workers", "0")
    finally:
        holder.kill()
        holder.wait()
    message = completed.stderr.strip().splitlines()[-1]  # after the progress line
    assert completed.returncode == 2 and "Traceback" not in completed.stderr, completed.stderr
    assert message.startswith("cosim sweep: error: 1 of 3 cases not run: another process is writing their folders")
    rows = read(tmp_path / "out" / "sweep.csv")
    assert sorted(r["noise.seed"] for r in rows) == ["1", "3"] and {r["status"] for r in rows} == {"ok"}
    rerun = run_sweep(study, out=tmp_path / "out", workers=0)  # the holder gone: its lock is stale
    assert (rerun.skipped, rerun.executed, rerun.failed) == (2, 1, 0)


def test_a_scheduler_file_that_is_none_is_one_line(tmp_path):
    study = write(tmp_path / "study.yaml", {"name": "s", "base": "base.yaml", "axes": {"noise.seed": [1]}})
    write(tmp_path / "base.yaml", base_scenario(duration=0.1))
    (tmp_path / "scheduler.json").write_text('{"type": "Scheduler"}')
    completed = cosim("sweep", study, "--scheduler", tmp_path / "scheduler.json", "--out", tmp_path / "out")
    message = completed.stderr.strip()
    assert completed.returncode == 2 and len(message.splitlines()) == 1, message
    assert "expected a scheduler file as dask scheduler --scheduler-file writes it" in message


def start_scheduler(scheduler_file: Path, **popen) -> subprocess.Popen:
    """A ``dask scheduler`` process writing ``scheduler_file``, returned once it has written it."""
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--scheduler-file",
                                  scheduler_file, "--no-dashboard", "--port", "0"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **popen)
    deadline = time.monotonic() + 60
    while not scheduler_file.exists():
        assert time.monotonic() < deadline and scheduler.poll() is None
        time.sleep(0.1)
    time.sleep(0.5)  # written, then read whole
    return scheduler


@pytest.mark.heavy
def test_a_lost_scheduler_is_an_interruption_that_keeps_the_finished_cases(tmp_path):
    """A real scheduler and worker processes; the scheduler killed while cases run: exit 130 and
    one line, no case marked failed for it, and a rerun runs only the cases still missing."""
    base = base_scenario(duration=600.0)  # seconds of work a case: some still running at the kill
    write(tmp_path / "base.yaml", base)
    study = write(tmp_path / "study.yaml", {"name": "lost", "base": "base.yaml", "outputs": {"timeseries": True},
                                            "axes": {"noise.seed": [1, 2, 3, 4, 5, 6]}})
    scheduler_file = tmp_path / "scheduler.json"
    scheduler = start_scheduler(scheduler_file)
    worker = None
    try:
        deadline = time.monotonic() + 60
        address = json.loads(scheduler_file.read_text())["address"]
        # in a session of its own: its worker processes outlive a lost scheduler, and are ended with it
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                   scheduler_file, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        sweep = subprocess.Popen([sys.executable, "-m", "cosim.cli", "sweep", str(study), "--out", str(tmp_path / "out"),
                                  "--scheduler", address], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while len((tmp_path / "out" / "sweep.csv").read_text().splitlines() if (tmp_path / "out" / "sweep.csv").exists()
                  else []) < 2:  # the header and a first case
            assert sweep.poll() is None and time.monotonic() < deadline + 120, sweep.communicate()
            time.sleep(0.1)
        scheduler.kill()
        _, stderr = sweep.communicate(timeout=120)
    finally:
        scheduler.kill()
        if worker is not None:
            os.killpg(worker.pid, signal.SIGKILL)
        for process in (scheduler, worker):
            if process is not None:
                process.wait()
        gone = time.monotonic() + 30
        while worker is not None and time.monotonic() < gone:  # its worker processes too
            try:
                os.killpg(worker.pid, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
    assert sweep.returncode == 130 and "Traceback" not in stderr, stderr
    # lost as a case is cancelled, or as a finished case's result is fetched
    assert re.match(r"cosim sweep: interrupted \(the (Dask scheduler|connection to the Dask cluster) was lost: ",
                    stderr.strip().splitlines()[-1]), stderr
    rows = read(tmp_path / "out" / "sweep.csv")
    assert rows and {r["status"] for r in rows} == {"ok"} and len(rows) < 6, rows
    rerun = run_sweep(study, out=tmp_path / "out", workers=0)
    assert (rerun.skipped, rerun.executed, rerun.failed) == (len(rows), 6 - len(rows), 0)
    serial = run_sweep(study, out=tmp_path / "serial", workers=0)
    assert rerun.results.read_bytes() == serial.results.read_bytes()


@pytest.mark.heavy
def test_a_worker_killed_mid_sweep_changes_no_row(tmp_path):
    """A real scheduler and a worker command of two processes; one process killed (SIGKILL)
    while it runs a case's task: its nanny starts it again, Dask runs the lost tasks elsewhere,
    and the ledger is the serial run's byte for byte."""
    from dask.distributed import Client

    write(tmp_path / "base.yaml", base_scenario(duration=240.0))  # about a second a trajectory
    study = write(tmp_path / "study.yaml", {"name": "killed", "base": "base.yaml",
                                            "axes": {"noise.seed": [1, 2, 3, 4, 5, 6]}})
    scheduler_file = tmp_path / "scheduler.json"
    shell = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    scheduler = start_scheduler(scheduler_file, env=shell, start_new_session=True)
    worker = sweep = None
    try:
        deadline = time.monotonic() + 60
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                   scheduler_file, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"], env=shell,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        with Client(scheduler_file=str(scheduler_file), timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            sweep = subprocess.Popen([sys.executable, "-m", "cosim.cli", "sweep", str(study), "--out",
                                      str(tmp_path / "out"), "--scheduler", str(scheduler_file)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            busy = []
            while not busy:  # a worker running one of the sweep's tasks
                assert sweep.poll() is None and time.monotonic() < deadline + 120, sweep.communicate()
                busy = [address for address, tasks in client.processing().items() if tasks]
                time.sleep(0.05)
            pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
            os.kill(pid, signal.SIGKILL)
            stdout, stderr = sweep.communicate(timeout=300)
            assert pid not in client.run(os.getpid).values()  # it died with its task; its nanny started another
    finally:
        for process in (sweep, scheduler, worker):
            if process is not None and process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL) if process is not sweep else process.kill()
            if process is not None:
                process.wait()
    assert sweep.returncode == 0 and "Traceback" not in stderr, stderr
    assert "6 cases, 0 already done, 6 run (0 failed)" in stdout, stdout
    serial = run_sweep(study, out=tmp_path / "serial", workers=0)
    assert (tmp_path / "out" / "sweep.csv").read_bytes() == serial.results.read_bytes()


def parquet_study(study, results="parquet"):
    spec = yaml.safe_load(study.read_text())
    spec["outputs"] = {"results": results}
    return write(study.parent / f"study_{results}.yaml", spec)


def same_rows(a, b):
    """Two frames of a sweep's rows hold the same values (the CSV's empty fields and the
    Parquet parts' nulls alike; every number exactly: the CSV writes repr)."""
    import pandas as pd

    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    def text(frame):
        return frame.astype(object).where(frame.notna(), "").astype(str).reset_index(drop=True)

    pd.testing.assert_frame_equal(text(a), text(b))


def test_parquet_parts_hold_the_csv_rows_and_a_resume_reads_only_their_index(tmp_path, study, monkeypatch):
    from cosim.studies import ledger
    from cosim.studies.ledger import read_results

    monkeypatch.setattr(ledger, "PART_ROWS", 2)  # several parts of a small study
    csv_run = run_sweep(study, out=tmp_path / "csv", workers=0)
    parts = parquet_study(study)
    first = run_sweep(parts, out=tmp_path / "parts", workers=0, limit=3)
    assert first.results == tmp_path / "parts" / "sweep" and not (tmp_path / "parts" / "sweep.csv").exists()
    opened = []
    with monkeypatch.context() as patched:  # the resume opens no part
        patched.setattr("pyarrow.parquet.read_table", lambda *a, **k: opened.append(a))
        second = run_sweep(parts, out=tmp_path / "parts", workers=0)
    assert not opened
    assert second.skipped == 3 and second.executed == 3
    assert len(list((tmp_path / "parts" / "sweep").glob("part-*.parquet"))) == 4  # 2 + 1 rows, twice
    same_rows(read_results(csv_run.results), read_results(second.results))
    same_rows(read_results(tmp_path / "csv"), read_results(tmp_path / "parts"))
    types = {f.name: str(f.type) for f in __import__("pyarrow.parquet").parquet.read_schema(
        next((tmp_path / "parts" / "sweep").glob("part-*.parquet")))}
    assert types["case"] == "int64" and types["MNEKF.T2"] == "double" and types["plant.parameters.T2"] == "string"
    assert json.loads((tmp_path / "parts" / "sweep.json").read_text())["results"] == "sweep/"


def test_a_part_never_listed_and_one_cut_short_are_removed_and_their_cases_run_again(tmp_path, study):
    from cosim.studies.ledger import read_results

    parts = parquet_study(study)
    whole = run_sweep(parts, out=tmp_path / "whole", workers=0)
    run_sweep(parts, out=tmp_path / "out", workers=0, limit=3)
    folder = tmp_path / "out" / "sweep"
    [written] = folder.glob("part-*.parquet")
    unlisted = folder / "part-000002.parquet"  # killed after writing a part, before listing it
    unlisted.write_bytes(written.read_bytes())
    (folder / "part-000003.parquet.partial").write_bytes(b"PAR1 cut short")
    index = folder / "index.csv"
    index.write_bytes(index.read_bytes()[:-7])  # and its last listed row cut short
    resumed = run_sweep(parts, out=tmp_path / "out", workers=0)
    assert "the last line of sweep/index.csv was cut short" in resumed.detail
    assert resumed.skipped == 2 and resumed.executed == 4
    assert not (folder / "part-000003.parquet.partial").exists()
    same_rows(read_results(whole.results), read_results(resumed.results))


def test_parts_of_other_columns_are_kept_aside_and_auto_follows_the_study_s_size(tmp_path, study, monkeypatch):
    from cosim.studies import ledger

    parts = parquet_study(study)
    run_sweep(parts, out=tmp_path / "out", workers=0, limit=2)
    spec = yaml.safe_load(parts.read_text())
    spec["axes"]["plant.parameters.T1"] = [0.0458]
    write(parts, spec)
    moved = run_sweep(parts, out=tmp_path / "out", workers=0)
    assert "sweep/ had other columns (another study?): kept aside as sweep.previous-1/" in moved.detail
    assert len(list((tmp_path / "out" / "sweep.previous-1").glob("part-*.parquet"))) == 1
    assert moved.executed == 6

    auto = parquet_study(study, "auto")
    monkeypatch.setattr(ledger, "PARQUET_ABOVE", 6)
    assert run_sweep(auto, out=tmp_path / "six", workers=0).results.name == "sweep.csv"
    monkeypatch.setattr(ledger, "PARQUET_ABOVE", 5)
    assert run_sweep(auto, out=tmp_path / "six", workers=0).results.name == "sweep.csv"  # a resume keeps its form
    assert run_sweep(auto, out=tmp_path / "five", workers=0).results.name == "sweep"
    monkeypatch.setattr(ledger.importlib.util, "find_spec", lambda name: None)  # pyarrow not installed
    without = run_sweep(auto, out=tmp_path / "without", workers=0)
    assert without.results.name == "sweep.csv" and 'pip install -e ".[parquet]"' in without.detail  # from the clone
    from cosim.studies.sweep import SweepError

    with pytest.raises(SweepError, match=r"outputs.results: parquet needs pyarrow: pip install -e \"\.\[parquet\]\""):
        run_sweep(parts, out=tmp_path / "none", workers=0)
    with pytest.raises(SweepError, match=r"holds an earlier run's Parquet parts; to resume it pip install"):
        run_sweep(auto, out=tmp_path / "five", workers=0)


@pytest.mark.heavy
def test_parquet_parts_of_a_local_cluster_read_as_the_serial_run_s(tmp_path, study):
    import pandas as pd

    from cosim.studies.ledger import read_results

    parts = parquet_study(study)
    serial = run_sweep(parts, out=tmp_path / "serial", workers=0)
    with dask_distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None) as cluster:
        distributed = run_sweep(parts, out=tmp_path / "dask", scheduler=cluster.scheduler_address)
    pd.testing.assert_frame_equal(read_results(serial.results), read_results(distributed.results))
    assert len(read_results(serial.results)) == 6
