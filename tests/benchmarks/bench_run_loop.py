"""Benchmark: the master's loop against a bare fmpy loop, `cosim run` against the floor, an hour.

    python tests/benchmarks/bench_run_loop.py [--hours 1.0] [--memory]

In one process, on scenarios/test4.yaml (12 s, 2401 steps; plant and controller FMUs):
- bare fmpy loop: the two FMUs by hand in test 4's order (set, get, set again, doStep each),
  same FMUs and inputs; the master without estimators; the master with test4's MNEKF
  (three members, closed-form ZOH); each the best of 7 rounds of all three, and its ratio
  to the bare loop;
- `cosim run scenarios/test4.yaml` as a user types it (figures, CSV and MAT), median of 5,
  against the floor ``python -c "import numpy, fmpy"`` started the same way
  (:mod:`reference`);
- ``--hours`` simulated hours of test 4 (0 to skip): the loop alone and the writing of CSV +
  MAT timed in one process (seconds of writing per simulated hour), and the whole command
  with figures against its own loop (``wall_time_s`` of its run.json).
``--memory`` adds the peak resident memory of runs of 1/10 and all of ``--hours``, each in a
process of its own: the recording goes to disk in chunks, so memory does not grow with the
length of the run.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference import cosim, floor_seconds, median_wall, timed  # noqa: E402

from cosim.run.estimators import build_estimators  # noqa: E402
from cosim.run import Simulation  # noqa: E402
from cosim.run.recorder import Recorder  # noqa: E402
from cosim.run import run_scenario  # noqa: E402
from cosim.scenario import load_scenario  # noqa: E402

SCENARIO = ROOT / "scenarios" / "test4.yaml"


def _slave(name: str, parameters: dict):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = ROOT / "fmus" / f"{name}.fmu"
    description = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in description.modelVariables}
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=name)
    slave.instantiate()
    if parameters:
        slave.setReal([vr[k] for k in parameters], list(parameters.values()))
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave, vr


def bare_loop(times: np.ndarray, w_ref: np.ndarray, m_load: np.ndarray) -> float:
    """Test 4's two FMUs by hand, in its order: the plant's states of t_k to the controller,
    whose torque of t_k drives the plant over the step."""
    plant, pv = _slave("TwoMassPlant", {"T2": 2 * 0.203})
    controller, cv = _slave("TwoMassController", {})
    plant_in, plant_out = [pv["me"], pv["mL"]], [pv["w1"], pv["w2"], pv["ms"]]
    controller_in, controller_out = [cv["wRef"], cv["w1"], cv["w2"], cv["ms"]], [cv["me"]]
    me = 0.0
    start = time.perf_counter()
    for k, t in enumerate(times):
        plant.setReal(plant_in, [me, m_load[k]])
        w1, w2, ms = plant.getReal(plant_out)
        controller.setReal(controller_in, [w_ref[k], w1, w2, ms])
        me = controller.getReal(controller_out)[0]
        if k + 1 < len(times):
            plant.setReal(plant_in[:1], [me])
            plant.doStep(t, 0.005)
            controller.doStep(t, 0.005)
    elapsed = time.perf_counter() - start
    for slave in (plant, controller):
        slave.terminate()
        slave.freeInstance()
    return elapsed


def master_loop(overrides: list[str], with_estimators: bool) -> float:
    scenario, document = load_scenario(SCENARIO, overrides)
    if not with_estimators:
        scenario = scenario.model_copy(update={"estimators": []})
    run = Simulation(scenario, document, build_estimators(scenario, document), progress=False)
    with tempfile.TemporaryDirectory() as folder:
        recorder = Recorder(Path(folder) / "raw", run.layout.columns)
        start = time.perf_counter()
        run.execute(recorder)
        elapsed = time.perf_counter() - start
        recorder.close()
    run.close()
    return elapsed


def peak_rss_during(function) -> tuple[float, int]:
    process = psutil.Process()
    peak = [process.memory_info().rss]
    done = threading.Event()

    def watch():
        while not done.is_set():
            peak[0] = max(peak[0], process.memory_info().rss)
            time.sleep(0.02)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    start = time.perf_counter()
    function()
    elapsed = time.perf_counter() - start
    done.set()
    watcher.join()
    return elapsed, peak[0]


def loop_figures(repeats: int = 7) -> dict:
    """µs per step of the bare fmpy loop and of the master without and with the MNEKF, each
    the best of ``repeats`` rounds that run all three in turn (a busy minute of a shared
    machine then slows all three, not one)."""
    scenario, _ = load_scenario(SCENARIO)
    times = np.arange(scenario.samples) * scenario.step
    from cosim.run.signals import build_signal

    w_ref = build_signal(scenario.signals["speed_reference"], ROOT).values(times)
    m_load = build_signal(scenario.signals["load_torque"], ROOT).values(times)
    loops = {"bare": lambda: bare_loop(times, w_ref, m_load), "master": lambda: master_loop([], False),
             "mnekf": lambda: master_loop([], True)}
    rounds = [{name: loop() for name, loop in loops.items()} for _ in range(repeats)]
    per_step = 1e6 / len(times)
    return {"steps": len(times), **{name: min(r[name] for r in rounds) * per_step for name in loops}}


def command_figures(repeats: int = 5) -> dict:
    """Median seconds of `cosim run scenarios/test4.yaml` (figures, CSV, MAT) and of the floor."""
    floor = floor_seconds(repeats)
    run = median_wall(cosim("run", SCENARIO, "--out", tempfile.mkdtemp(), "--force"), repeats)
    return {"floor": floor, "run": run}


def hour_figures(hours: float = 1.0) -> dict:
    """``hours`` of test 4: loop and writing (CSV + MAT) timed apart in one process, and the
    whole command with figures against the loop its run.json reports."""
    duration = hours * 3600
    completed = subprocess.run([sys.executable, __file__, "--phases", f"{duration:g}", tempfile.mkdtemp()],
                               check=True, capture_output=True, text=True)
    loop, writing = (float(v) for v in completed.stdout.split())
    folder = Path(tempfile.mkdtemp())
    whole, _ = timed(cosim("run", SCENARIO, "--out", folder, "--force", "--set", f"duration={duration:g}",
                           "--set", "outputs.formats=[csv, mat]"))
    status = json.loads((folder / "run.json").read_text())
    size = sum(f.stat().st_size for f in folder.glob("timeseries.*"))
    return {"hours": hours, "loop": loop, "writing": writing, "writing_per_hour": writing / hours,
            "whole": whole, "whole_loop": status["wall_time_s"], "files_MiB": size / 2**20}


def memory_figures(hours: float) -> list[str]:
    lines = []
    for figures in (False, True):
        lines.append(f"long runs (csv + mat, {'with' if figures else 'no'} figures): peak resident memory against "
                     "the simulated length")
        for duration in (hours * 360, hours * 3600):
            # each run in a process of its own: a peak is then that run's, not the high-water
            # mark the allocator kept from the run before
            folder = tempfile.mkdtemp()
            completed = subprocess.run([sys.executable, __file__, "--one-run", f"{duration:g}", str(figures), folder],
                                       check=True, capture_output=True, text=True)
            elapsed, peak = (float(v) for v in completed.stdout.split())
            steps = int(round(duration / 0.005)) + 1
            size = sum(f.stat().st_size for f in Path(folder).glob("timeseries.*"))
            lines.append(f"  {duration:7g} s = {steps:7d} steps in {elapsed:6.1f} s ({elapsed / steps * 1e6:4.0f} "
                         f"us/step, files {size / 2**20:5.0f} MiB): peak RSS {peak / 2**20:4.0f} MiB")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0, help="length of the long run (0 to skip)")
    parser.add_argument("--memory", action="store_true", help="peak memory of long runs, each in its own process")
    args = parser.parse_args()
    loop = loop_figures()
    print(f"test4, {loop['steps']} steps, best of 7 rounds of the three loops:")
    print(f"  bare fmpy loop (2 FMUs: set/get/doStep) {loop['bare']:7.1f} us/step")
    print(f"  master, no estimator                  {loop['master']:7.1f} us/step  ratio {loop['master'] / loop['bare']:5.2f}")
    print(f"  master with the MNEKF (3 members)     {loop['mnekf']:7.1f} us/step  ratio {loop['mnekf'] / loop['bare']:5.2f}")
    command = command_figures()
    print(f"  `cosim run scenarios/test4.yaml` (figures, CSV + MAT), median of 5: {command['run']:.2f} s; floor "
          f"`python -c \"import numpy, fmpy\"` {command['floor']:.2f} s; ratio {command['run'] / command['floor']:.1f}")
    if args.hours > 0:
        hour = hour_figures(args.hours)
        print(f"{args.hours:g} simulated hours of test4 ({hour['files_MiB']:.0f} MiB of CSV + MAT):")
        print(f"  loop {hour['loop']:.1f} s, writing CSV + MAT {hour['writing']:.1f} s "
              f"({hour['writing_per_hour']:.1f} s per simulated hour)")
        print(f"  whole command with figures {hour['whole']:.1f} s, its loop {hour['whole_loop']:.1f} s: ratio "
              f"{hour['whole'] / hour['whole_loop']:.2f}")
        if args.memory:
            print("\n".join(memory_figures(args.hours)))


def phases(duration: str, folder: str) -> None:
    """The loop and the writing of CSV + MAT of one run, timed apart; prints both."""
    from cosim.run.recorder import write_formats

    overrides = [f"duration={duration}"]
    scenario, document = load_scenario(SCENARIO, overrides)
    run = Simulation(scenario, document, build_estimators(scenario, document), progress=False)
    recorder = Recorder(Path(folder) / "raw", run.layout.columns)
    start = time.perf_counter()
    run.execute(recorder)
    data = recorder.close()
    loop = time.perf_counter() - start
    run.close()
    start = time.perf_counter()
    problems = write_formats(Path(folder), run.layout.columns, data, ["csv", "mat"])
    writing = time.perf_counter() - start
    assert not problems, problems
    print(loop, writing)


def one_run(duration: str, figures: str, folder: str) -> None:
    """One long run in this process; prints its wall time and peak resident memory."""
    overrides = [f"duration={duration}", f"outputs.figures={figures.lower()}", "outputs.formats=[csv, mat]"]
    elapsed, peak = peak_rss_during(lambda: run_scenario(SCENARIO, overrides, out=folder))
    print(elapsed, peak)


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--one-run":
        one_run(*sys.argv[2:])
    elif len(sys.argv) == 4 and sys.argv[1] == "--phases":
        phases(*sys.argv[2:])
    else:
        main()
