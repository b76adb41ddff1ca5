"""Running our FMUs and SSPs in third-party masters (the ``interop`` extra): OSP libcosim
through libcosimpy, Vico ecos through ecospy and its ``ecos`` program.

Both step every FMU on the values of the previous communication point (Jacobi): an
estimator FMU fed by the plant sees the plant's outputs of t_k during the step from t_k,
and its outputs after that step are the estimate of sample k, as in our master.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import stat
import sys
from pathlib import Path


def environment_lib() -> Path:
    """The virtual environment's ``lib/``, where the tbb package puts ``libtbb.so.12``."""
    return Path(sys.prefix) / "lib"


def load_tbb() -> None:
    """Load TBB into this process before ecospy: its library needs ``libtbb.so.12``, which the
    loader does not look for in the environment unless LD_LIBRARY_PATH says so."""
    library = environment_lib() / "libtbb.so.12"
    if library.exists():
        ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)


def ecos_program(folder: Path) -> Path:
    """ecospy's ``ecos`` command-line program, copied to ``folder`` as an executable (the
    wheel installs it without the executable bit)."""
    import ecospy

    source = Path(ecospy.__file__).parent / "binaries" / "ecos"
    target = Path(folder) / "ecos"
    shutil.copy2(source, target)
    target.chmod(target.stat().st_mode | stat.S_IXUSR)
    return target


def ecos_environment() -> dict:
    """The environment for running ``ecos``: TBB found in the virtual environment."""
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = os.pathsep.join(filter(None, [str(environment_lib()), env.get("LD_LIBRARY_PATH")]))
    return env


def libcosim_run(ssp: Path, steps: int, observe: dict[str, list[str]]) -> dict[str, list[list[float]]]:
    """Step the SSP's system ``steps`` times in libcosim; ``observe`` names the variables of
    each instance read after every step: returns ``{instance: rows}``."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp))
    return _libcosim_steps(execution, steps, observe)


def _libcosim_steps(execution, steps: int, observe: dict[str, list[str]]):
    from libcosimpy.CosimObserver import CosimObserver

    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    targets = {}
    for instance, names in observe.items():
        index = execution.slave_index_from_instance_name(instance)
        references = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        targets[instance] = (index, [references[n] for n in names])
    rows = {instance: [] for instance in observe}
    for _ in range(steps):
        execution.step()
        for instance, (index, references) in targets.items():
            rows[instance].append(observer.last_real_values(index, references))
    return rows


def libcosim_api_run(components: dict[str, Path], initial: dict[str, dict[str, float]],
                     connections: list[tuple[str, str, str, str]], step: float, steps: int,
                     observe: dict[str, list[str]]) -> dict[str, list[list[float]]]:
    """The same system built through libcosim's API instead of an SSP."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(int(round(step * 1e9)))
    index, references = {}, {}
    for name, path in components.items():
        index[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=name))
        references[name] = {v.name.decode(): v.reference for v in execution.slave_variables(index[name])}
    for name, values in initial.items():
        for variable, value in values.items():
            execution.real_initial_value(index[name], references[name][variable], value)
    for source, output, sink, input_ in connections:
        execution.connect_real_variables(index[source], references[source][output], index[sink],
                                         references[sink][input_])
    return _libcosim_steps(execution, steps, observe)


def ecos_run(step: float, steps: int, observe: dict[str, list[str]], ssp: Path | None = None,
             components: dict[str, Path] | None = None, initial: dict | None = None,
             connections: list[tuple[str, str, str, str]] | None = None) -> dict[str, list[list[float]]]:
    """Step a system in ecos, from an SSP (its parameter set ``scenario``) or built through
    ecospy's structure API; returns ``{instance: rows}`` read after every step."""
    load_tbb()
    from ecospy import EcosSimulation, EcosSimulationStructure

    if ssp is not None:
        simulation = EcosSimulation(step_size=step, ssp_path=str(ssp))
        simulation.init(parameter_set="scenario")
    else:
        structure = EcosSimulationStructure()
        for name, path in components.items():
            structure.add_model(name, str(path))
        for source, output, sink, input_ in connections:
            structure.make_real_connection(f"{source}::{output}", f"{sink}::{input_}")
        structure.add_parameter_set("initial", {f"{name}::{variable}": value for name, values in initial.items()
                                                for variable, value in values.items()})
        simulation = EcosSimulation(step_size=step, structure=structure)
        simulation.init(parameter_set="initial")
    rows = {instance: [] for instance in observe}
    try:
        for _ in range(steps):
            simulation.step()
            for instance, names in observe.items():
                rows[instance].append([simulation.get_real(f"{instance}::{n}") for n in names])
    finally:
        simulation.terminate()
        simulation.free()
    return rows
