"""The estimator exported as C for a drive's controller (``cosim export-estimator --kind
embedded``): the host build equals the in-process estimator, the float export follows the
double one, and built for Cortex-M7 (double and float) and Cortex-M4F (float) it runs
bare-metal under QEMU and equals its host build to within what rounding explains; it links
only what its scenario uses."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

import cortex_m
from conftest import ROOT
from cosim.export.embedded import MARK
from cosim.scenario import load_scenario
from cosim.studies.sweep import simulate_trajectory
from numerics import UNIT_ROUNDOFF, assert_fmu_rounds_like_the_kernel, column_bounds, scale_error
from scenario_support import cosim
import tiers

pytestmark = pytest.mark.xdist_group("embedded")

IDENTIFY = ROOT / "scenarios" / "identify.yaml"
TEMPLATES = {"identify": IDENTIFY, "bench": ROOT / "scenarios" / "bench.yaml",
             "identify_recording": ROOT / "scenarios" / "identify_recording.yaml"}
# the unit roundoff of each number type: the float build commits float's rounding errors where
# the double one commits double's, and the recursion carries both alike (tests/numerics.py)
ROUNDOFF = {"double": UNIT_ROUNDOFF, "float": float(np.finfo(np.float32).eps) / 2}


def variant(tmp_path: Path, name: str, **estimator) -> Path:
    """identify.yaml with its estimator's settings changed, beside the shipped FMUs."""
    document = yaml.safe_load(IDENTIFY.read_text())
    document["plant"]["fmu"] = str(ROOT / "fmus" / "TwoMassPlant.fmu")
    for component in document["components"]:
        component["fmu"] = str(ROOT / "fmus" / Path(component["fmu"]).name)
    document["estimators"][0].update(estimator)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    """Scenarios whose exports compile in different features: the template (change detection),
    the bench (an encoder read a sample late), the motor and shaft identified (the opening,
    lost members held, the load-step test)."""
    folder = tmp_path_factory.mktemp("scenarios")
    return {"identify": IDENTIFY, "bench": TEMPLATES["bench"],
            "motor": variant(folder, "motor", identify=["T1", "T2", "Tc"])}


@pytest.fixture(scope="module")
def runs():
    """Each scenario's plant run once: what its estimator saw (me, w1)."""
    cache = {}

    def run(path: Path):
        if path not in cache:
            columns = simulate_trajectory(str(path), {})
            cache[path] = (columns["me"], columns["w1_measured"])
        return cache[path]

    return run


def export(path: Path, precision: str, out: Path) -> Path:
    completed = cosim("export-estimator", path, "--kind", "embedded", "--precision", precision, "-o", out)
    assert completed.returncode == 0, completed.stderr
    return out


def host_run(folder: Path, me, w1, precision: str, flags: str = "") -> np.ndarray:
    """The export's host example built (its Makefile) and run on the samples: its columns."""
    if shutil.which("make") is None:
        pytest.skip("the export's host example is built with make: apt-get install make (as .ci/run does)")
    completed = subprocess.run(["make", "-s", "-B", "-C", str(folder), f"CFLAGS=-Wall -Wextra -Werror {flags}"],
                               capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    samples = "".join(f"{float(a)!r} {float(b)!r}\n" for a, b in zip(cortex_m.as_real(me, precision),
                                                                      cortex_m.as_real(w1, precision)))
    completed = subprocess.run([str(folder / "example")], input=samples, capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    return np.loadtxt(io.StringIO(completed.stdout), delimiter=",", skiprows=1, ndmin=2)


def in_process(path: Path, me, w1):
    """The scenario's in-process estimator's columns, and the numpy estimator's replay."""
    scenario, _ = load_scenario(path)
    spec = scenario.estimators[0]
    estimator = spec.build(scenario.step)
    expected = np.zeros((len(me), len(estimator.columns)))
    for k in range(len(me)):
        estimator.step_into(me[k], w1[k], expected[k])
    numpy_spec = spec.model_copy(update={"backend": "numpy"})
    return expected, estimator.columns, numpy_spec, scenario.step


@pytest.mark.parametrize("name", tiers.axis(["identify", "bench", "motor"], default=["identify"]))
def test_the_host_build_equals_the_in_process_estimator(scenarios, runs, tmp_path, name):
    """Bit for bit where both are compiled with the kernel's own flags; under other flags
    (CI's second pass contracts into FMAs) within the computation's bound."""
    path = scenarios[name]
    me, w1 = runs(path)
    folder = export(path, "double", tmp_path / "double")
    got = host_run(folder, me, w1, "double", os.environ.get("MNEKF_CFLAGS", ""))
    expected, columns, numpy_spec, Ts = in_process(path, me, w1)
    assert got.shape == expected.shape
    assert_fmu_rounds_like_the_kernel(got, expected, lambda u, v: numpy_spec.build(Ts).run(u, v), (me, w1),
                                      list(columns))


@pytest.mark.heavy
@pytest.mark.parametrize("name, precision", [("identify", "double"), ("identify", "float"), ("motor", "float"),
                                             ("bench", "float")])
def test_moving_the_time_origin_changes_no_bit(scenarios, runs, tmp_path, name, precision):
    """A drive runs for days: the export moves its time origin on by MNEKF_EMBEDDED_SHIFT samples
    once the count reaches twice that (float holds sample numbers exactly to 2^24 only). Shifted
    by one period (so, in the run's 1601 samples, every 400 or so) the estimate is the same, bit
    for bit, as never shifted."""
    path = scenarios[name]
    me, w1 = runs(path)
    folder = export(path, precision, tmp_path / "export")
    never = host_run(folder, me, w1, precision)
    often = host_run(folder, me, w1, precision, "-DMNEKF_EMBEDDED_SHIFT=MNEKF_EMBEDDED_PERIOD")
    period = int((folder / "mnekf_embedded.c").read_text().split("#define MNEKF_EMBEDDED_PERIOD ")[1].split("L")[0])
    assert len(me) >= 4 * period  # it did shift, more than once
    assert np.array_equal(never, often, equal_nan=False)


@pytest.mark.heavy
@pytest.mark.parametrize("name", TEMPLATES)
def test_the_float_export_follows_the_double_one_on_the_templates(runs, tmp_path, name):
    """Every column within the bound float's rounding explains (the double bound of
    tests/numerics.py, scaled by the ratio of the unit roundoffs), and the final T2 within 1e-4
    of the double one's: the accuracy a float controller is to keep."""
    path = TEMPLATES[name]
    me, w1 = runs(path)
    results = {p: host_run(export(path, p, tmp_path / p), me, w1, p) for p in ("double", "float")}
    _, columns, numpy_spec, Ts = in_process(path, me[:1], w1[:1])
    bounds = column_bounds(lambda: numpy_spec.build(Ts), (me, w1))
    scale = ROUNDOFF["float"] / ROUNDOFF["double"]
    for j, column in enumerate(columns):
        if column in bounds:
            error = scale_error(results["float"][:, j], results["double"][:, j])
            assert error <= bounds[column] * scale, f"{column}: {error:.2e} > {bounds[column] * scale:.2e}"
    T2 = list(columns).index(f"{numpy_spec.name}.T2")
    assert abs(results["float"][-1, T2] / results["double"][-1, T2] - 1) <= 1e-4


@pytest.fixture(scope="module")
def template_runs(tmp_path_factory, runs):
    """identify.yaml exported in both number types, its samples, the host builds' columns and
    the bounds of its columns."""
    folder = tmp_path_factory.mktemp("embedded")
    me, w1 = runs(IDENTIFY)
    exports = {p: export(IDENTIFY, p, folder / p) for p in ("double", "float")}
    host = {p: host_run(exports[p], me, w1, p) for p in exports}
    _, columns, numpy_spec, Ts = in_process(IDENTIFY, me[:1], w1[:1])
    bounds = column_bounds(lambda: numpy_spec.build(Ts), (me, w1))
    return {"folder": folder, "exports": exports, "me": me, "w1": w1, "host": host, "columns": list(columns),
            "bounds": bounds}


@pytest.mark.heavy
@pytest.mark.parametrize("target", cortex_m.TARGETS)
def test_under_qemu_the_export_equals_its_host_build(template_runs, target):
    """identify.yaml's export, bare-metal under QEMU, on the template's run: every column within
    the bound of its number type (the libraries' sin and cos differ from the host's by an ulp or
    so; a Cortex-M4F's newlib computes them in float, the M7's in double)."""
    if cortex_m.missing():
        pytest.skip(cortex_m.missing())
    r = template_runs
    precision = cortex_m.TARGETS[target][2]
    out = r["folder"] / target.replace(" ", "_")
    elf = cortex_m.build(r["exports"][precision], target, cortex_m.as_real(r["me"], precision),
                         cortex_m.as_real(r["w1"], precision), out)
    got = cortex_m.columns_of(cortex_m.run(elf, target), precision)
    host = r["host"][precision]
    assert got.shape == host.shape
    scale = ROUNDOFF[precision] / ROUNDOFF["double"]
    for j, column in enumerate(r["columns"]):
        if column in r["bounds"]:
            error = scale_error(got[:, j], host[:, j])
            assert error <= r["bounds"][column] * scale, f"{column}: {error:.2e} > {r['bounds'][column] * scale:.2e}"
        else:  # the change flag: a decision, the same
            assert np.array_equal(got[:, j], host[:, j]), column


# the kernel's functions of features identify.yaml does not use: the Euler discretisations,
# the load-step test, lost members, the opening, the shaft's and the motor's parameters
UNUSED = ("euler", "matmul", "load_after_update", "load_walk", "load_through_prediction", "load_reset",
          "hold_lost", "far_from", "open_walk", "excess_update_n", "excess_predict_n", "inverse_T1",
          "mnekf_run", "mnekf_bank_update", "mnekf_bank_predict", "mnekf_bank_reset", "mnekf_online_row")
LIBRARY = {"float": {"memcpy", "memset", "sqrtf", "sinf", "cosf", "expf", "logf"},
           "double": {"memcpy", "memset", "sqrt", "sin", "cos", "exp", "log"}}


@pytest.mark.heavy
def test_the_export_links_only_what_its_scenario_uses(template_runs):
    """identify.yaml's float export for a Cortex-M4F, with change detection: built without
    inlining (so that every function the code keeps is a symbol), the image holds none of the
    kernel's functions its features leave out, and the export calls nothing of the C library
    but memcpy, memset and the maths of its number type."""
    if cortex_m.missing():
        pytest.skip(cortex_m.missing())
    r = template_runs
    out = r["folder"] / "no_inlining"
    elf = cortex_m.build(r["exports"]["float"], "M4F float", cortex_m.as_real(r["me"][:2], "float"),
                         cortex_m.as_real(r["w1"][:2], "float"), out, extra=("-fno-inline",))
    names = {name.split(".")[0] for name in cortex_m.symbols(elf)}
    assert "detect_run" in names and "glr_accumulate" in names  # what it uses is there, uninlined
    assert not names & set(UNUSED), sorted(names & set(UNUSED))
    undefined = subprocess.run([cortex_m.ARM.replace("gcc", "nm"), "--undefined-only", out / "mnekf_embedded.o"],
                               capture_output=True, text=True, check=True).stdout.split()
    assert {s for s in undefined if s != "U"} <= LIBRARY["float"]


@pytest.mark.heavy
def test_the_readme_states_the_static_storage_the_image_has(template_runs):
    """The README's bytes of static storage are the export's bss less its few structs of pointers."""
    if cortex_m.missing():
        pytest.skip(cortex_m.missing())
    r = template_runs
    out = r["folder"] / "footprint"
    cortex_m.build(r["exports"]["float"], "M4F float", cortex_m.as_real(r["me"][:2], "float"),
                   cortex_m.as_real(r["w1"][:2], "float"), out)
    readme = (r["exports"]["float"] / "README.md").read_text()
    stated = int(readme.split("Static storage of the state and the last estimate: ")[1].split()[0])
    bss = cortex_m.footprint(out / "image.map")["bss"]
    assert stated <= bss <= stated + 512


@pytest.mark.heavy
def test_a_cplusplus_firmware_calls_the_c_build(template_runs, tmp_path):
    """The API has C linkage: a C++ file that includes the header links against the C object
    and steps it."""
    compiler = shutil.which("c++")
    if compiler is None:
        pytest.skip("the C++ check needs a C++ compiler: apt-get install g++ (as .ci/run does)")
    folder = template_runs["exports"]["double"]
    (tmp_path / "main.cpp").write_text(
        '#include "mnekf_embedded.h"\n'
        "int main() {\n"
        "    mnekf_real columns[MNEKF_EMBEDDED_COLUMNS];\n"
        "    int failed;\n"
        "    mnekf_embedded_init();\n"
        "    if (mnekf_embedded_step(0.1, 0.0, &failed) != MNEKF_OK) return 1;\n"
        "    return mnekf_embedded_read(columns) && columns[MNEKF_EMBEDDED_T2] > 0 ? 0 : 1;\n"
        "}\n")
    objects = []
    for command, source in ((["cc", "-std=c99"], folder / "mnekf_embedded.c"), ([compiler], tmp_path / "main.cpp")):
        objects.append(tmp_path / (source.stem + ".o"))
        completed = subprocess.run([*command, "-O2", "-Wall", "-Wextra", "-Werror", f"-I{folder}", "-c", source,
                                    "-o", objects[-1]], capture_output=True, text=True)
        assert completed.returncode == 0, completed.stderr
    completed = subprocess.run([compiler, *objects, "-lm", "-o", tmp_path / "firmware"], capture_output=True, text=True)
    assert completed.returncode == 0, completed.stderr
    assert subprocess.run([tmp_path / "firmware"]).returncode == 0


def test_an_export_replaces_only_an_earlier_export(tmp_path):
    folder = export(IDENTIFY, "float", tmp_path / "out")
    assert (folder / MARK).is_file()
    (folder / "mnekf_embedded.c").write_text("stale")
    export(IDENTIFY, "double", folder)  # an earlier export: replaced whole
    assert "mnekf_real is double" in (folder / "mnekf_config.h").read_text()
    assert "stale" not in (folder / "mnekf_embedded.c").read_text()
    (folder / "main.c").write_text("the user's")  # now it holds a file cosim did not write
    completed = cosim("export-estimator", IDENTIFY, "--kind", "embedded", "--precision", "float", "-o", folder)
    assert completed.returncode == 2 and "did not write" in completed.stderr
    assert (folder / "main.c").read_text() == "the user's"
    assert "mnekf_real is double" in (folder / "mnekf_config.h").read_text()  # untouched
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    completed = cosim("export-estimator", IDENTIFY, "--kind", "embedded", "--precision", "float", "-o", mine)
    assert completed.returncode == 2 and (mine / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "out"]  # no staging folder left


@pytest.mark.parametrize("arguments, words", [
    (["--kind", "embedded"], "expected --precision float"),
    (["--kind", "native", "--precision", "float"], "only there"),
    (["--kind", "embedded", "--precision", "half"], "invalid choice"),
])
def test_precision_goes_with_the_embedded_kind_only(tmp_path, arguments, words):
    completed = cosim("export-estimator", IDENTIFY, *arguments, "-o", tmp_path / "out.fmu")
    assert completed.returncode == 2 and words in completed.stderr, completed.stderr
    assert "Traceback" not in completed.stderr

