"""Benchmark: µs per 5 ms macro step of the estimator in and around its exported FMUs.

    python tests/benchmarks/bench_export.py [--repeats R]

Rows (medians of R repeats after a warm-up, this machine):

- our master with test4's MNEKF in process (native kernel), and with the native and the
  Python estimator FMU in its place (``cosim run`` on test4, the loop only);
- OSP libcosim and Vico ecos stepping the plant FMU and the estimator FMU from the SSP of
  ``scenarios/export_step.yaml`` (the masters' set-up excluded: the time of 2N steps less
  that of N steps, over N) (same plant and estimator; an SSP has no time-varying
  signal sources, so not test4's reference), native and Python estimator FMUs;
- memory kept per instantiation of each estimator FMU (1000 instantiate/step/free cycles).
"""

from __future__ import annotations

import argparse
import gc
import sys
import tempfile
import time
from pathlib import Path

import psutil
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))

from cosim.export import interop  # noqa: E402
from fmu_support import release_loaded_pythonfmu  # noqa: E402

TEST4 = ROOT / "scenarios" / "test4.yaml"
STEP = ROOT / "scenarios" / "export_step.yaml"


def median(values):
    values = sorted(values)
    return values[len(values) // 2]


def master_us(scenario_path: Path, repeats: int) -> float:
    from cosim.run import Simulation
    from cosim.run.estimators import build_estimators, close_estimators
    from cosim.run.recorder import Recorder
    from cosim.scenario import load_scenario

    times = []
    for _ in range(repeats + 1):
        scenario, document = load_scenario(scenario_path)
        estimators = build_estimators(scenario, document)
        simulation = Simulation(scenario, document, estimators, progress=False)
        with tempfile.TemporaryDirectory() as folder:
            recorder = Recorder(Path(folder) / "raw", simulation.layout.columns)
            start = time.perf_counter()
            simulation.execute(recorder)
            times.append((time.perf_counter() - start) / scenario.samples * 1e6)
            recorder.close()
        simulation.close()
        close_estimators(estimators)
    return median(times[1:])


def third_party_us(run, steps: int, repeats: int) -> float:
    """Per step, without the master's set-up: (time of 2N steps - time of N steps) / N."""
    def seconds(n):
        start = time.perf_counter()
        run(n)
        return time.perf_counter() - start

    seconds(steps)  # warm-up
    return median([(seconds(2 * steps) - seconds(steps)) / steps * 1e6 for _ in range(repeats)])


def kept_per_instantiation(path: Path) -> float:
    from fmu_support import LoggedFMU

    fmu = LoggedFMU(path)
    slave = fmu.slave("cycles")
    slave.fmi2FreeInstance(slave.component)

    def cycles(n):
        for _ in range(n):
            slave.instantiate(callbacks=fmu.callbacks)
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            for k in range(5):
                slave.doStep(k * 0.005, 0.005)
            slave.terminate()
            slave.fmi2FreeInstance(slave.component)

    process = psutil.Process()
    cycles(200)
    gc.collect()
    before = process.memory_info().rss
    cycles(1000)
    gc.collect()
    fmu.close()
    return (process.memory_info().rss - before) / 1000


def main() -> None:
    from cosim.export import export_estimator
    from cosim.export.ssp import export_ssp
    from cosim.scenario import load_scenario

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    scenario, document = load_scenario(TEST4)
    step_scenario, step_document = load_scenario(STEP)
    fmus, ssps = {}, {}
    for kind in ("native", "python"):
        fmus[kind] = export_estimator(scenario, None, kind, folder / f"MNEKF_{kind}.fmu")
        ssps[kind] = export_ssp(step_scenario, step_document, None, kind, folder / f"step_{kind}.ssp")
    rows = [("our master, test4, MNEKF in process (native)", master_us(TEST4, args.repeats))]
    for kind in ("native", "python"):
        data = yaml.safe_load(TEST4.read_text())
        for spec in [data["plant"], *data.get("components", [])]:
            spec["fmu"] = str((TEST4.parent / spec["fmu"]).resolve())
        data["estimators"] = [{"name": "MNEKF", "type": "FMU", "fmu": str(fmus[kind])}]
        path = folder / f"test4_{kind}.yaml"
        path.write_text(yaml.safe_dump(data))
        rows.append((f"our master, test4, {kind} estimator FMU", master_us(path, args.repeats)))
    observe = {"MNEKF": ["fused.T2"]}
    steps = step_scenario.samples - 1
    for kind in ("native", "python"):
        rows.append((f"libcosim, export_step SSP, {kind} estimator FMU",
                     third_party_us(lambda n, k=kind: interop.libcosim_run(ssps[k], n, observe), steps, args.repeats)))
    rows.append(("ecos, export_step SSP, native estimator FMU",
                 third_party_us(lambda n: interop.ecos_run(0.005, n, observe, ssp=ssps["native"]), steps,
                                args.repeats)))
    print(f"median of {args.repeats} repeats after a warm-up; µs per 5 ms macro step (plant FMUs + estimator)")
    for label, value in rows:
        print(f"  {label:<52} {value:8.1f}")
    print("memory kept per instantiation (1000 instantiate / step / free cycles, library loaded)")
    for kind in ("native", "python"):
        print(f"  {kind} estimator FMU {kept_per_instantiation(fmus[kind]):10.0f} B")
    release_loaded_pythonfmu()  # PythonFMU's double release at exit (cosim.fmi.cosimulation.release_embedded_python)


if __name__ == "__main__":
    main()
