"""`cosim run`: outputs, determinism, replay of a recording, stepping order (acceptance 1, 3, 5)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import scipy.io

from conftest import ROOT
from cosim.run import run_scenario
from scenario_support import base_scenario, cosim, write

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run


def test_cosim_run_test4_writes_everything(tmp_path):
    completed = cosim("run", ROOT / "scenarios" / "test4.yaml", "--out", tmp_path / "test4")
    assert completed.returncode == 0, completed.stderr
    assert "Traceback" not in completed.stderr
    folder = tmp_path / "test4"
    for name in ("timeseries.csv", "timeseries.mat", "metrics.json", "metrics.csv", "scenario.resolved.yaml",
                 "run.json", "figures/figure3.png", "figures/figure4.png"):
        assert (folder / name).stat().st_size > 0, name
    lines = completed.stdout.splitlines()
    assert lines[0].split() == ["Δw1", "Δw2", "Δms", "ΔmL", "ΔT2"]
    assert any(line.startswith("MNEKF.NEKF3 ") for line in lines)
    assert "complete" in lines[-1]
    metrics = json.loads((folder / "metrics.json").read_text())
    assert set(metrics["absolute"]) == {"MNEKF", "MNEKF.NEKF1", "MNEKF.NEKF2", "MNEKF.NEKF3"}
    assert set(metrics["absolute"]["MNEKF"]) == {"w1", "w2", "ms", "mL", "T2"}
    assert metrics["relative"]["MNEKF"]["T2"] == 100.0
    status = json.loads((folder / "run.json").read_text())
    assert status["complete"] and status["plant"]["guid"].startswith("{")
    assert status["versions"]["fmpy"]
    frame = pd.read_csv(folder / "timeseries.csv")
    assert len(frame) == status["samples_planned"] == 2401
    mat = scipy.io.loadmat(folder / "timeseries.mat", squeeze_me=True)
    assert np.array_equal(mat["MNEKF_T2"], frame["MNEKF.T2"].to_numpy())
    # the truth is never noisy; the estimators saw the noisy copy
    assert np.std(frame["w1_measured"] - frame["w1"]) == pytest.approx(0.002, rel=0.1)


def test_parquet_output_equals_csv(tmp_path):
    pytest.importorskip("pyarrow")
    spec = base_scenario()
    spec["outputs"]["formats"] = ["csv", "parquet", "mat"]
    result = run_scenario(write(tmp_path / "s.yaml", spec), out=tmp_path / "out")
    parquet = pd.read_parquet(tmp_path / "out" / "timeseries.parquet")
    csv_frame = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert list(parquet.columns) == list(csv_frame.columns)
    assert np.array_equal(parquet.to_numpy(), csv_frame.to_numpy(), equal_nan=True)
    assert np.array_equal(parquet["MNEKF.T2"].to_numpy(), result.columns["MNEKF.T2"])


def test_same_scenario_and_seed_twice_is_bit_identical(tmp_path):
    scenario = write(tmp_path / "s.yaml", base_scenario())
    first = run_scenario(scenario, out=tmp_path / "a")
    second = run_scenario(scenario, out=tmp_path / "b")
    assert (tmp_path / "a" / "timeseries.csv").read_bytes() == (tmp_path / "b" / "timeseries.csv").read_bytes()
    assert first.absolute == second.absolute
    other = run_scenario(scenario, ["noise.seed=4"], out=tmp_path / "c")
    assert other.absolute != first.absolute


def test_replaying_a_recording_gives_identical_estimates(tmp_path):
    scenario = write(tmp_path / "s.yaml", base_scenario())
    original = run_scenario(scenario, out=tmp_path / "run")
    replay = base_scenario(
        name="replay",
        plant={"recording": str(tmp_path / "run" / "timeseries.csv"), "columns": {"w1": "w1_measured"}, "T2": "3 T2N"},
        noise={"seed": 0, "std": {}},
        signals={},
    )
    # the same filters: R as the co-simulation resolved it (R: auto would read it off the recording)
    for spec, ran in zip(replay["estimators"], original.scenario.estimators):
        spec["filter"] = {**spec.get("filter", {}), "R": ran.filter.R}
    replayed = run_scenario(write(tmp_path / "replay.yaml", replay), out=tmp_path / "replay")
    for column in ("MNEKF.T2", "MNEKF.w2", "MNEKF.NEKF1.weight", "NEKF.mL"):
        assert np.array_equal(original.columns[column], replayed.columns[column]), column


def test_an_estimate_reaches_the_plant_one_step_later(tmp_path, drive_fmu):
    """connections: NEKF.w1 (scaled) drives the FMU's load torque; stepping the FMU by
    hand with the estimate of the previous sample reproduces the run bit for bit."""
    from fmu_support import LoggedFMU

    spec = base_scenario(
        plant={"fmu": str(drive_fmu), "parameters": {"T2": "2 T2N"}, "inputs": {"wRef": "speed_reference"}},
        connections=[{"from": "NEKF.w1", "to": "plant.mL", "scale": 0.5}],
        truth={"mL": None, "T2": "T2"},
    )
    result = run_scenario(write(tmp_path / "s.yaml", spec), out=tmp_path / "out")
    estimate = result.columns["NEKF.w1"]
    fmu = LoggedFMU(drive_fmu)
    slave = fmu.slave()
    slave.setReal([fmu.vr["T2"]], [2 * 0.203])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    w2 = []
    for k, t in enumerate(result.columns["time"]):
        if k > 0:
            slave.setReal([fmu.vr["mL"]], [0.5 * estimate[k - 1]])
        slave.setReal([fmu.vr["wRef"]], [result.columns["speed_reference"][k]])
        w2.append(slave.getReal([fmu.vr["w2"]])[0])
        if k + 1 < len(result.columns["time"]):
            slave.doStep(float(t), 0.005)
    slave.freeInstance()
    fmu.close()
    assert np.array_equal(np.array(w2), result.columns["w2"])


def test_parameter_event_changes_the_plant_and_the_reference_T2(tmp_path):
    spec = base_scenario(plant={"fmu": base_scenario()["plant"]["fmu"], "parameters": {"T2": "1 T2N"},
                                "events": [{"time": 0.5, "set": {"T2": "4 T2N"}}]})
    result = run_scenario(write(tmp_path / "s.yaml", spec), out=tmp_path / "out")
    T2 = result.columns["T2"] / 0.203
    time = result.columns["time"]
    assert np.all(T2[time < 0.5 - 1e-9] == pytest.approx(1.0)) and np.all(T2[time >= 0.5 - 1e-9] == pytest.approx(4.0))


def test_figures_are_png_and_pdf_on_request(tmp_path):
    scenario = base_scenario(outputs={"figures": True, "formats": ["csv"], "figure_formats": ["png", "pdf"]})
    path = write(tmp_path / "pdf.yaml", scenario)
    completed = cosim("run", path, "--out", tmp_path / "out")
    assert completed.returncode == 0, completed.stderr
    for name in ("figure3.png", "figure3.pdf", "figure4.png", "figure4.pdf"):
        assert (tmp_path / "out" / "figures" / name).read_bytes()[:4] in (b"\x89PNG", b"%PDF"), name


# -- the results folder: owned while written, replaced whole ---------------------------------

import os  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402


def start_run(path, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", str(path), "--out", str(out), *map(str, extra)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def long_scenario(tmp_path, seconds=60.0):
    return write(tmp_path / "long.yaml", base_scenario(duration=seconds, outputs={"figures": False, "formats": ["csv"]}))


def wait_for_lock(out, process, timeout=30.0):
    lock = out.with_name(out.name + ".lock")
    deadline = time.monotonic() + timeout
    while not lock.exists():
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.05)


@pytest.mark.heavy
def test_a_second_run_into_a_busy_folder_is_refused_and_the_first_completes(tmp_path):
    out = tmp_path / "out"
    first = start_run(long_scenario(tmp_path, 600.0), out)  # seconds of work: still running when the second starts
    wait_for_lock(out, first)
    second = cosim("run", long_scenario(tmp_path, 600.0), "--out", out)
    assert second.returncode == 2 and "another cosim run" in second.stderr, second.stderr
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    frame = pd.read_csv(out / "timeseries.csv")
    assert len(frame) == 120001 and frame["time"].is_monotonic_increasing
    assert not out.with_name("out.lock").exists() and not list(tmp_path.glob(".out.writing-*"))


def test_a_rerun_replaces_the_whole_result_set(tmp_path):
    out = tmp_path / "out"
    with_everything = base_scenario(outputs={"figures": True, "formats": ["csv", "parquet", "mat"]})
    assert cosim("run", write(tmp_path / "a.yaml", with_everything), "--out", out).returncode == 0
    assert (out / "timeseries.parquet").exists() and (out / "figures" / "figure4.png").exists()
    csv_only = base_scenario(outputs={"figures": False, "formats": ["csv"]})
    completed = cosim("run", write(tmp_path / "b.yaml", csv_only), "--out", out)
    assert completed.returncode == 0, completed.stderr
    assert sorted(p.name for p in out.iterdir()) == ["metrics.csv", "metrics.json", "report.html", "run.json",
                                                     "scenario.resolved.yaml", "timeseries.csv"]


def test_a_folder_that_is_not_a_results_folder_is_never_replaced_not_even_with_force(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    scenario = write(tmp_path / "s.yaml", base_scenario())
    for force in ((), ("--force",)):
        completed = cosim("run", scenario, "--out", out, *force)
        assert completed.returncode == 2 and "not a results folder" in completed.stderr, completed.stderr
        assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]
        assert (out / "thesis.tex").read_text() == "precious"
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    completed = cosim("run", scenario, "--out", a_file)
    assert completed.returncode == 2 and "it is a file" in completed.stderr


def test_force_never_removes_the_scenario_being_run_or_its_neighbours(tmp_path):
    folder = tmp_path / "scx"
    folder.mkdir()
    scenario = write(folder / "base.yaml", base_scenario())
    (folder / "notes.txt").write_text("mine")
    completed = cosim("run", scenario, "--out", folder, "--force")
    assert completed.returncode == 2 and "which this run reads" in completed.stderr, completed.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["base.yaml", "notes.txt"]
    # the same once the folder is a results folder of ours as well
    assert cosim("run", scenario, "--out", tmp_path / "elsewhere").returncode == 0
    (tmp_path / "elsewhere" / "run.json").rename(folder / "run.json")
    completed = cosim("run", scenario, "--out", folder, "--force")
    assert completed.returncode == 2 and "which this run reads" in completed.stderr, completed.stderr
    assert (folder / "base.yaml").exists() and (folder / "notes.txt").read_text() == "mine"


def test_a_users_file_in_a_results_folder_is_kept_with_force_and_refused_without(tmp_path):
    scenario = write(tmp_path / "s.yaml", base_scenario())
    out = tmp_path / "out"
    assert cosim("run", scenario, "--out", out).returncode == 0
    (out / "my_plot.py").write_text("print('mine')")
    completed = cosim("run", scenario, "--out", out)
    assert completed.returncode == 2 and "my_plot.py" in completed.stderr and "--force" in completed.stderr
    completed = cosim("run", scenario, "--out", out, "--force")
    assert completed.returncode == 0, completed.stderr
    assert (out / "my_plot.py").read_text() == "print('mine')" and json.loads((out / "run.json").read_text())["complete"]


def test_the_staging_folders_of_killed_runs_are_removed_and_live_ones_kept(tmp_path):
    scenario = write(tmp_path / "s.yaml", base_scenario())
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for kind in ("writing", "previous"):
        leftover = tmp_path / f".out.{kind}-{dead.pid}"
        leftover.mkdir()
        (leftover / ".timeseries.raw").write_bytes(b"\0" * 1024)
    alive = tmp_path / f".out.writing-{os.getppid()}"  # a live process (not ours to remove)
    alive.mkdir()
    other = tmp_path / f".other.writing-{dead.pid}"  # a staging folder of another target
    other.mkdir()
    assert cosim("run", scenario, "--out", tmp_path / "out").returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == sorted([alive.name, other.name])


def terminated_run(tmp_path, out) -> tuple[str, str]:
    """A 600 s run into ``out`` sent SIGTERM a second after it began writing: its stdout and
    stderr (returncode 1 asserted)."""
    process = start_run(long_scenario(tmp_path, 600.0), out)
    wait_for_lock(out, process)
    time.sleep(1.0)
    process.send_signal(signal.SIGTERM)
    stdout, stderr = process.communicate(timeout=300)
    assert process.returncode == 1, stderr
    return stdout, stderr


def test_sigterm_stops_the_run_like_ctrl_c_and_keeps_what_it_recorded(tmp_path):
    out = tmp_path / "out"
    stdout, stderr = terminated_run(tmp_path, out)
    status = json.loads((out / "run.json").read_text())
    assert status["complete"] is False and "interrupted" in status["stopped"]["message"]
    assert len(pd.read_csv(out / "timeseries.csv")) == status["samples_recorded"] > 0
    # the checks saw part of the data: not trusted, and no "the model fits" said of it
    identification = status["identification"]
    assert not identification["trusted"] and identification["innovations"]["consistent"] is not True
    assert any(w.startswith("MNEKF: the run stopped at ") and "(interrupted by the user)" in w
               for w in identification["warnings"]), identification["warnings"]
    line = next(line for line in stdout.splitlines() if line.startswith("MNEKF: T2 ="))
    assert "the model fits" not in line, line
    assert not (out / ".timeseries.raw").exists()
    assert not out.with_name("out.lock").exists() and not list(tmp_path.glob(".out.writing-*"))


def test_an_interrupted_run_leaves_a_complete_earlier_result_as_it_was(tmp_path):
    """SIGTERM in the loop into a folder that holds a complete result: that result stays byte
    for byte, the partial run goes to OUT.incomplete, and the run says so."""
    out = tmp_path / "out"
    assert cosim("run", write(tmp_path / "small.yaml", base_scenario(duration=0.5)), "--out", out).returncode == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    stdout, stderr = terminated_run(tmp_path, out)
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    aside = tmp_path / "out.incomplete"
    status = json.loads((aside / "run.json").read_text())
    assert status["complete"] is False and "interrupted" in status["stopped"]["message"]
    assert f"results in {aside} (the complete earlier results in {out} are kept)" in stdout


def test_an_interruption_while_writing_keeps_the_recording_and_goes_on_up(tmp_path, monkeypatch):
    """Ctrl-C or SIGTERM while the outputs are written: the run is kept as incomplete, and the
    interruption reaches the caller (a sweep stops, `cosim run` exits 130), not an error."""
    from cosim.run import outputs

    def interrupted(self, recorded):
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs.OutputWriter, "write", interrupted)
    with pytest.raises(KeyboardInterrupt, match="while writing; what was recorded is kept in"):
        run_scenario(write(tmp_path / "s.yaml", base_scenario()), out=tmp_path / "out", figures=False)
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    assert status["complete"] is False and "interrupted while writing" in status["stopped"]["message"]
    assert (tmp_path / "out" / ".timeseries.raw").stat().st_size > 0


@pytest.mark.heavy
def test_every_shipped_scenarios_resolved_file_runs_from_elsewhere_with_the_same_results(tmp_path):
    for name in ("test1", "paper/test1_slow", "identify_recording"):
        first = tmp_path / name
        completed = cosim("run", ROOT / "scenarios" / f"{name}.yaml", "--out", first, "--no-figures")
        assert completed.returncode == 0, completed.stderr
        elsewhere = tmp_path / "elsewhere"
        elsewhere.mkdir(exist_ok=True)
        again = cosim("run", first / "scenario.resolved.yaml", "--out", tmp_path / f"{name}_again", "--no-figures",
                      cwd=elsewhere)
        assert again.returncode == 0, again.stderr
        assert (first / "timeseries.csv").read_bytes() == (tmp_path / f"{name}_again" / "timeseries.csv").read_bytes()


def test_an_estimate_ending_at_its_clipping_bound_is_reported(tmp_path):
    scenario = base_scenario(outputs={"figures": False, "formats": ["csv"]})
    # the true T2 (3 T2N = 0.609 s) lies above the interval the filter may use (T2 <= 0.5 s)
    scenario["estimators"] = [{"name": "NEKF", "type": "NEKF", "initial_T2": "0.6 T2N",
                               "filter": {"discretisation": "zoh", "inv_T2_bounds": [2.0, 9.8]}}]
    path = write(tmp_path / "clip.yaml", scenario)
    completed = cosim("run", path, "--out", tmp_path / "out")
    assert completed.returncode == 0, completed.stderr
    assert "clipping bound 0.5 s" in completed.stderr  # 1 / 2.0, the upper bound of T2
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    assert any(p.startswith("NEKF: T2 was at its clipping bound") for p in status["problems"])
    assert status["identification"]["trusted"] is False
    assert "NEKF" not in status["identification"]["innovations"]["estimators"]  # no verdict on its fit
    assert "the model fits" not in completed.stdout + completed.stderr


ROOT_ONLY = pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                               reason="mounting the small file system needs root (CI runs as root)")
FULL_WHEN = pytest.mark.parametrize("size", ["1M", "3M"], ids=["full while recording", "full while writing the CSV"])


@pytest.fixture
def small_disk(tmp_path, size):
    """A tmpfs of ``size`` (the tests run as root, as CI does) for a run of about 4 MiB."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(disk)], capture_output=True)
    assert mounted.returncode == 0, mounted.stderr
    yield disk
    subprocess.run(["umount", str(disk)], check=True)


def cosim_on_a_disk_that_fills(*args) -> subprocess.CompletedProcess:
    """``cosim`` where the disk had room when the run was checked (cosim.run.runner.check_room)
    and is filled during it, as by another writer: the check is told of a free terabyte."""
    script = ("import collections, sys; import cosim.run.runner as runner; "
              "usage = collections.namedtuple('usage', 'total used free')(2**40, 0, 2**40); "
              "runner.shutil = type('shutil', (), {'disk_usage': staticmethod(lambda path: usage)}); "
              "from cosim.cli import main; sys.exit(main(sys.argv[1:]))")
    return subprocess.run([sys.executable, "-c", script, *map(str, args)], capture_output=True, text=True)


@ROOT_ONLY
@pytest.mark.parametrize("size", ["1M"])
def test_a_run_whose_files_cannot_fit_is_refused_before_its_first_step(tmp_path, small_disk):
    scenario = write(tmp_path / "big.yaml", base_scenario(duration=60.0, outputs={"figures": False, "formats": ["csv"]}))
    completed = cosim("run", scenario, "--out", small_disk / "out")
    message = completed.stderr.strip()
    assert completed.returncode == 2 and len(message.splitlines()) == 1, message
    assert "the run's files may take up to" in message and "(12,001 samples x" in message, message
    assert f"and {small_disk} has 0.0 GB free: shorten duration, raise step" in message, message
    assert list(small_disk.iterdir()) == []  # nothing begun: no folder, no lock, no staging


@ROOT_ONLY
@FULL_WHEN
def test_a_full_disk_is_a_clear_error_and_leaves_no_folder_that_looks_complete(tmp_path, small_disk):
    disk = small_disk
    scenario = write(tmp_path / "big.yaml", base_scenario(duration=60.0, outputs={"figures": False, "formats": ["csv"]}))
    completed = cosim_on_a_disk_that_fills("run", scenario, "--out", disk / "out")
    message = completed.stderr.strip()
    assert completed.returncode == 2 and len(message.splitlines()) == 1, message
    assert "No space left" in message and "Traceback" not in message
    status = disk / "out" / "run.json"
    assert not status.exists() or json.loads(status.read_text())["complete"] is False
    assert not (disk / "out.lock").exists()


@ROOT_ONLY
@FULL_WHEN
def test_a_full_disk_leaves_the_complete_earlier_result_untouched(tmp_path, small_disk):
    """A complete earlier result in the target stays byte for byte; this run's data go beside it."""
    disk = small_disk
    small = write(tmp_path / "small.yaml", base_scenario(duration=0.5))
    assert cosim("run", small, "--out", disk / "out").returncode == 0
    before = {p.relative_to(disk): p.read_bytes() for p in (disk / "out").rglob("*") if p.is_file()}
    big = write(tmp_path / "big.yaml", base_scenario(duration=60.0, outputs={"figures": False, "formats": ["csv"]}))
    completed = cosim_on_a_disk_that_fills("run", big, "--out", disk / "out")
    assert completed.returncode == 2 and "No space left" in completed.stderr, completed.stderr
    assert "earlier results" in completed.stderr and "Traceback" not in completed.stderr
    after = {p.relative_to(disk): p.read_bytes() for p in (disk / "out").rglob("*") if p.is_file()}
    assert after == before
    aside = disk / "out.incomplete"
    assert aside.is_dir() and not (aside / "timeseries.csv").exists() and not (aside / "metrics.json").exists()
    status = aside / "run.json"
    assert not status.exists() or json.loads(status.read_text())["complete"] is False
    assert not (disk / "out.lock").exists() and not list(disk.glob(".out.*"))


def test_the_room_a_run_is_refused_for_bounds_what_it_writes(tmp_path):
    """check_room's estimate (cosim.run.runner.BYTES_PER_VALUE) is an upper bound of the files a
    run leaves, so that a refusal never stops a run that would have fitted by much, and a run
    whose files cannot fit is refused before its first step, saying how much and where."""
    from cosim.run.folder import ResultsFolderError
    from cosim.run.runner import BYTES_PER_COLUMN, BYTES_PER_VALUE, check_room

    result = run_scenario(ROOT / "scenarios" / "test4.yaml", ["duration=2.0"], out=tmp_path / "run", figures=False)
    samples, columns = result.scenario.samples, len(result.columns)
    for fmt, name in (("csv", "timeseries.csv"), ("mat", "timeseries.mat")):
        written = (tmp_path / "run" / name).stat().st_size
        bound = columns * (samples * BYTES_PER_VALUE[fmt] + BYTES_PER_COLUMN)
        # the CSV's values take 20-25 characters (17 digits and an exponent or a point), MAT's 8 bytes
        assert 0.6 * bound <= written <= bound, (fmt, written, bound)
    with pytest.raises(ResultsFolderError, match=r"up to .* GB \(401 samples x 10,000,000 columns in csv, mat\) and "
                                                 r".* GB free: shorten duration"):
        check_room(result.scenario, 10_000_000, tmp_path)


def test_a_stopped_run_is_not_trusted_and_a_diverged_estimator_says_only_that():
    """Two estimators in a run that stopped when one's filter diverged: that one has one warning
    in the place of its checks and no innovation test; the other was judged on part of the data,
    so it is not trusted and its fit is not said, while a misfit still is."""
    from cosim.run.trust import Identification

    def judged(consistent_nekf: bool) -> Identification:
        return Identification(warnings=["MNEKF: T2 has not settled", "NEKF: T2 has not settled"],
                              estimates={"MNEKF": {"T2": 0.2, "T2_std": None}, "NEKF": {"T2": 0.2, "T2_std": None}},
                              innovations={"MNEKF": {"consistent": True}, "NEKF": {"consistent": consistent_nekf}})

    result = judged(True).stopped(3.25, "estimator MNEKF.NEKF2 diverged at sample 650", 12.0, diverged="MNEKF.NEKF2")
    mnekf = [w for w in result.warnings if w.startswith("MNEKF:")]
    assert mnekf == [w for w in mnekf if "MNEKF.NEKF2 diverged at 3.250 s" in w] and len(mnekf) == 1
    assert any(w.startswith("NEKF: the run stopped at 3.250 s of 12 s (estimator MNEKF.NEKF2") for w in result.warnings)
    assert "NEKF: T2 has not settled" in result.warnings  # its own findings stand
    assert result.innovations == {} and not result.as_json()["trusted"]
    assert all("fits the data" not in line for line in result.lines())
    misfit = judged(False).stopped(3.25, "interrupted by the user", 12.0)
    assert misfit.innovations == {"NEKF": {"consistent": False}}
    assert any("NEKF: " in line and "does NOT fit" in line for line in misfit.lines())
