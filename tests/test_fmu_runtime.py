"""The FMU at run time: tunable T2, life cycle, memory, refused calls (acceptance 4 and 5)."""

from __future__ import annotations

import gc

import numpy as np
import psutil
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from scipy.integrate import solve_ivp

from conftest import T2N
from fmu_support import LoggedFMU

T1, TC, OMEGA0, XI, ME_MAX = 0.203, 0.0026, 40.0, 0.7, 3.0


@pytest.fixture
def fmu(drive_fmu):
    loaded = LoggedFMU(drive_fmu)
    yield loaded
    loaded.close()


def initialised(fmu, **parameters):
    slave = fmu.slave()
    for name, value in parameters.items():
        slave.setReal([fmu.vr[name]], [value])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave


def closed_loop_reference(t_end, t_switch, T2_before, T2_after, w_ref, m_load):
    """The Drive equations (Plant.mo, StateController.mo) integrated by scipy."""
    T2d = T2N
    KI = T1 * T2d * TC * OMEGA0**4
    KP = 4 * XI * T1 * T2d * TC * OMEGA0**3
    k1 = ((4 * XI**2 + 2) * T1 * T2d * TC * OMEGA0**2 - T1 - T2d) / T2d
    k2 = 4 * XI * T1 * OMEGA0
    Taw = KP / KI

    def rhs(t, x, T2):
        w1, w2, ms, mI = x
        demand = KP * (w_ref(t) - w2) + mI - k1 * ms - k2 * (w1 - w2)
        me = min(max(demand, -ME_MAX), ME_MAX)
        return [
            (me - ms) / T1,
            (ms - m_load(t)) / T2,
            (w1 - w2) / TC,
            KI * (w_ref(t) - w2) + (me - demand) / Taw,
        ]

    grid = np.arange(0, int(round(t_end / 0.005)) + 1) * 0.005
    states = []
    x = [0.0, 0.0, 0.0, 0.0]
    for k in range(len(grid) - 1):
        T2 = T2_before if grid[k] < t_switch - 1e-12 else T2_after
        states.append(x)
        # integrate step by step: the references switch only at grid points
        t0 = grid[k]
        sol = solve_ivp(lambda t, y: rhs(t0, y, T2), (t0, grid[k + 1]), x, rtol=1e-10, atol=1e-12)
        x = list(sol.y[:, -1])
    states.append(x)
    return grid, np.array(states)


def test_changing_T2_mid_run_changes_the_dynamics_as_the_model_says(fmu):
    w_ref = lambda t: 0.0 if t < 0.1 else 1.0  # noqa: E731
    m_load = lambda t: 0.0 if t < 2.5 else 0.7  # noqa: E731
    t_switch, t_end = 2.0, 4.0
    grid, expected = closed_loop_reference(t_end, t_switch, T2N, 5 * T2N, w_ref, m_load)

    def run(change: bool) -> np.ndarray:
        slave = initialised(fmu)
        refs = [fmu.vr[n] for n in ("plant.w1", "plant.w2", "plant.ms", "controller.mI")]
        out = []
        for k, t in enumerate(grid):
            if change and abs(t - t_switch) < 1e-9:
                slave.setReal([fmu.vr["T2"]], [5 * T2N])
                w1, w2, ms, mL, dw2, plant_T2 = slave.getReal(
                    [fmu.vr[n] for n in ("w1", "w2", "ms", "mL", "der(plant.w2)", "plant.T2")]
                )
                assert plant_T2 == 5 * T2N
                assert dw2 == pytest.approx((ms - mL) / (5 * T2N), rel=1e-12)
            slave.setReal([fmu.vr["wRef"], fmu.vr["mL"]], [w_ref(t), m_load(t)])
            out.append(slave.getReal(refs))
            if k + 1 < len(grid):
                slave.doStep(float(t), 0.005)
        slave.freeInstance()
        return np.array(out)

    changed, unchanged = run(True), run(False)
    error = np.abs(changed - expected).max(axis=0)
    assert np.all(error < 1e-4), error
    after = grid > 2.6
    # the load step after the change answers with the heavier load side: a clearly
    # different, slower speed dip
    assert np.abs(changed[after, 1] - unchanged[after, 1]).max() > 0.01
    assert np.array_equal(changed[grid <= t_switch], unchanged[grid <= t_switch])


def test_refused_calls_return_error_and_log(fmu):
    slave = fmu.slave()
    with pytest.raises(FMICallException) as info:
        slave.doStep(0.0, 0.005)
    assert info.value.status == 3
    assert "fmi2DoStep is not allowed in mode 'instantiated'" in fmu.messages[-1][1]

    with pytest.raises(FMICallException):
        slave.setReal([fmu.vr["T2"]], [-0.1])
    assert fmu.messages[-1] == (3, "T2: value -0.1 is below its minimum 1e-06")
    with pytest.raises(FMICallException):
        slave.setReal([fmu.vr["T2"]], [0.0])
    with pytest.raises(FMICallException):
        slave.setReal([fmu.vr["wRef"]], [float("nan")])
    assert "not finite" in fmu.messages[-1][1]
    with pytest.raises(FMICallException):
        slave.setReal([fmu.vr["w1"]], [1.0])
    assert "w1 cannot be set" in fmu.messages[-1][1]
    with pytest.raises(FMICallException):  # FMI 2.0: values are read from initialisation mode on
        slave.getReal([fmu.vr["T2"]])
    assert "fmi2GetReal is not allowed in mode 'instantiated'" in fmu.messages[-1][1]

    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        slave.getReal([10_000])
    assert "unknown value reference 10000" in fmu.messages[-1][1]
    # refused calls leave the instance usable and unchanged
    assert slave.getReal([fmu.vr["T2"]]) == [T2N]
    slave.exitInitializationMode()
    with pytest.raises(FMICallException):
        slave.doStep(0.0, -0.005)
    assert "communication step size -0.005 must be positive" in fmu.messages[-1][1]
    with pytest.raises(FMICallException):
        slave.doStep(1.0, 0.005)
    assert "differs from the FMU time" in fmu.messages[-1][1]
    with pytest.raises(FMICallException):
        slave.setReal([fmu.vr["internalStepSize"]], [1e-3])
    assert "internalStepSize cannot be set in mode 'step complete'" in fmu.messages[-1][1]
    slave.setReal([fmu.vr["T2"]], [2 * T2N])  # tunable during the run
    slave.doStep(0.0, 0.005)
    slave.terminate()
    slave.freeInstance()


def test_fmu_state_roundtrip(fmu):
    slave = initialised(fmu)
    slave.setReal([fmu.vr["wRef"]], [1.0])
    for k in range(20):
        slave.doStep(k * 0.005, 0.005)
    state = slave.getFMUstate()
    blob = slave.serializeFMUstate(state)
    first = []
    for k in range(20, 40):
        slave.doStep(k * 0.005, 0.005)
        first.append(slave.getReal([fmu.vr["w2"], fmu.vr["ms"]]))
    restored = slave.deSerializeFMUstate(blob)
    slave.setFMUstate(restored)
    second = []
    for k in range(20, 40):
        slave.doStep(k * 0.005, 0.005)
        second.append(slave.getReal([fmu.vr["w2"], fmu.vr["ms"]]))
    assert first == second
    slave.freeFMUstate(state)
    slave.freeFMUstate(restored)
    slave.freeInstance()


def test_thousand_lifecycles_do_not_grow_memory(fmu):
    """1000 instantiate / step / reset / free cycles of the FMU in one process.

    The shared library stays loaded (fmpy's FMU2Slave reloads it per object, which costs
    the Python side about half a KiB per cycle and says nothing about the FMU), and every
    cycle goes through fmpy's wrappers of the FMI functions.
    """
    process = psutil.Process()
    slave = fmu.slave("cycles")
    slave.fmi2FreeInstance(slave.component)

    def cycles(n):
        for i in range(n):
            slave.instantiate(callbacks=fmu.callbacks)
            slave.setReal([fmu.vr["T2"]], [T2N * (1 + i % 5)])
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            slave.setReal([fmu.vr["wRef"]], [1.0])
            for k in range(10):
                slave.doStep(k * 0.005, 0.005)
            state = slave.getFMUstate()
            slave.serializeFMUstate(state)
            slave.freeFMUstate(state)
            slave.reset()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            slave.doStep(0.0, 0.005)
            slave.terminate()
            slave.fmi2FreeInstance(slave.component)

    cycles(200)  # warm up the allocator and ctypes' caches
    gc.collect()
    before = process.memory_info().rss
    cycles(1000)
    gc.collect()
    growth = process.memory_info().rss - before
    print(f"RSS growth over 1000 instantiate/step/reset/free cycles: {growth / 1024:.0f} KiB")
    assert growth < 64 * 1024
    slave.freeLibrary()


def test_percent_signs_from_the_importer_are_text_not_formats(fmu):
    """The logger's message is a printf format: a GUID or an instance name with '%s' in it
    must come out as text (it crashed the host when passed as the format)."""
    guid = "{%s%s%s%s%s%s%08x}"
    slave = FMU2Slave(guid=guid, unzipDirectory=fmu.directory, instanceName="percent%s%n",
                      modelIdentifier=fmu.description.coSimulation.modelIdentifier)
    with pytest.raises(Exception):
        slave.instantiate(callbacks=fmu.callbacks)
    assert guid in fmu.messages[-1][1], fmu.messages[-1]


def test_debug_logging_honours_its_categories_and_a_null_category_array(fmu):
    from fmpy.fmi2 import fmi2True

    slave = fmu.slave("categories")
    with pytest.raises(FMICallException):  # refused with fmi2Error, no crash
        slave.fmi2SetDebugLogging(slave.component, fmi2True, 1, None)
    assert "category array is NULL" in fmu.messages[-1][1]
    seen = []
    for logging_on, categories in ((False, []), (True, ["logStatusError"]), (True, ["logAll"]), (True, [])):
        slave.reset()
        slave.setDebugLogging(logging_on, categories)
        before = len(fmu.messages)
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        seen.append(any("initialised" in m for _, m in fmu.messages[before:]))
    assert seen == [False, False, True, True]
    slave.terminate()
    slave.freeInstance()


def test_a_truncated_binary_is_a_clear_error_not_a_crash_and_leaves_nothing_behind(tmp_path, drive_fmu):
    """A truncated .so crashes a process that loads it (SIGBUS): probed in a child first."""
    import os
    import subprocess
    import sys
    import zipfile

    broken = tmp_path / "TwoMassDrive.fmu"
    with zipfile.ZipFile(drive_fmu) as source, zipfile.ZipFile(broken, "w") as target:
        for item in source.infolist():
            data = source.read(item.filename)
            target.writestr(item, data[: len(data) // 3] if item.filename.endswith(".so") else data)
    scenario = tmp_path / "s.yaml"
    from scenario_support import base_scenario, write

    write(scenario, base_scenario(plant={"fmu": str(broken), "parameters": {"T2": "3 T2N"}}))
    private = tmp_path / "tmp"  # the run's own temporary folder: what it leaves there is its own
    private.mkdir()
    completed = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scenario), "--out", str(tmp_path / "o")],
                               capture_output=True, text=True, env={**os.environ, "TMPDIR": str(private)})
    assert completed.returncode == 2, completed.stderr
    assert "cannot be loaded" in completed.stderr and "Traceback" not in completed.stderr
    assert not list(private.iterdir()), list(private.iterdir())



def test_a_huge_step_and_a_corrupted_state_are_refused(fmu):
    slave = initialised(fmu)
    with pytest.raises(FMICallException):
        slave.doStep(0.0, 1e6)  # 4e9 internal steps: minutes inside one call
    assert "more than 1e+06 internal steps" in fmu.messages[-1][1]
    slave.doStep(0.0, 0.005)  # the instance is still usable
    state = slave.getFMUstate()
    serialized = bytearray(slave.serializeFMUstate(state))
    slave.freeFMUstate(state)
    restored = slave.deSerializeFMUstate(bytes(serialized))
    slave.setFMUstate(restored)
    serialized[40] ^= 0x01  # one bit of a value flipped, the header intact
    with pytest.raises(FMICallException):
        slave.deSerializeFMUstate(bytes(serialized))
    assert "corrupted" in fmu.messages[-1][1]
    slave.terminate()
    with pytest.raises(FMICallException):
        slave.terminate()  # only from 'step complete'
    slave.freeInstance()


def test_each_fmu_keeps_its_own_log_messages_with_several_open(project_root):
    """fmpy's logger proxy has one target per process; our runtimes dispatch by environment,
    so an FMU's refusal is quoted from its own log, not from the last FMU opened."""
    from cosim.fmi import FmuRuntime, PlantError

    plant = FmuRuntime(project_root / "fmus" / "TwoMassPlant.fmu", "plant")
    controller = FmuRuntime(project_root / "fmus" / "TwoMassController.fmu", "controller")
    try:
        with pytest.raises(PlantError) as info:
            plant.set(plant.references(["T2"], "parameter"), [-1.0], "setting T2")
        assert "T2: value -1 is below its minimum" in str(info.value)
        assert any("T2" in m for m in plant.log) and not any("T2" in m for m in controller.log)
    finally:
        plant.close()
        controller.close()


def test_a_freed_fmus_logger_leaves_no_dangling_target_for_the_next(project_root, tmp_path):
    """fmpy's logger proxy calls the logger registered last, process-wide. Our runtimes and the
    tests' helpers all register one logger that lives as long as the process: after they are
    closed and collected, an FMU with fmpy's default (proxied) callbacks still logs safely.
    A helper with a ctypes logger of its own crashed here (segmentation fault) at the first
    message after it was collected; a subprocess, so that a crash is a failure, not the end."""
    import subprocess
    import sys

    fmu = project_root / "fmus" / "TwoMassDrive.fmu"
    script = f"""
import gc, sys
sys.path.insert(0, {str(project_root / "tests")!r})
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from cosim.fmi import FmuRuntime
from fmu_support import LoggedFMU

FmuRuntime({str(fmu)!r}, "runtime").close()
helper = LoggedFMU({str(fmu)!r})  # registered last: the proxy's target, if it had its own
helper.slave("helper").freeInstance()
helper.close()
del helper
gc.collect()
description = read_model_description({str(fmu)!r})
slave = FMU2Slave(guid=description.guid, unzipDirectory=extract({str(fmu)!r}, {str(tmp_path / "fmu")!r}),
                  modelIdentifier=description.coSimulation.modelIdentifier, instanceName="after")
slave.instantiate(loggingOn=True)  # fmpy's default callbacks: through its proxy
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()  # logs
slave.terminate()
slave.freeInstance()
print("done")
"""
    completed = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert completed.returncode == 0 and "done" in completed.stdout, completed.stderr[-2000:]
