"""CI: the wheel works for an engineer who never clones the repository.

    python .ci/check_wheel.py        (from a clone whose environment has the project installed)

Builds the platform wheel and the sdist (which must build the same wheel), installs the wheel into a fresh virtual environment,
and there, with a PATH that holds no C compiler (only the environment's own ``bin``: CMake
is there, as fmpy's PyPI dependency ``cmake``, but nothing to compile with), writes a working folder with ``cosim init`` for every template and runs each of its
scenarios. Every run's ``metrics.json`` and ``timeseries.csv`` must equal, byte for byte, those
of the same scenario run from the clone. ``cosim run test4`` must find the shipped template by
name, and ``cosim build-fmu`` must say what it needs instead of failing somewhere inside CMake
(as must the Python estimator FMU without pythonfmu, naming the installed package's extra).
``auditwheel show`` must find the wheel consistent with a manylinux tag (nothing to repair: the
kernel links only the C library).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.shipped import TEMPLATES  # noqa: E402


def run(command: list, **kwargs) -> subprocess.CompletedProcess:
    completed = subprocess.run([str(c) for c in command], capture_output=True, text=True, **kwargs)
    if completed.returncode != 0 and kwargs.get("check", True) is not False:
        sys.exit(f"{' '.join(map(str, command))} failed ({completed.returncode}):\n{completed.stdout}\n{completed.stderr}")
    return completed


def same_results(ours: Path, theirs: Path) -> list[str]:
    return [name for name in ("metrics.json", "timeseries.csv")
            if (ours / name).read_bytes() != (theirs / name).read_bytes()]


def main() -> int:
    with tempfile.TemporaryDirectory() as temporary:
        work = Path(temporary)
        run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", work / "dist", ROOT])
        run([sys.executable, "-m", "build", "--sdist", "-o", work / "dist", ROOT])
        wheel = next((work / "dist").glob("*.whl"))
        sdist = next((work / "dist").glob("*.tar.gz"))
        print(f"built {wheel.name} and {sdist.name}")
        # the sdist builds the same wheel: the kernel compiled, every template and FMU inside
        run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", work / "from_sdist", sdist])
        ours, theirs = (sorted(zipfile.ZipFile(w).namelist()) for w in (wheel, next((work / "from_sdist").glob("*.whl"))))
        if ours != theirs:
            sys.exit(f"the sdist's wheel differs in its files: {sorted(set(ours) ^ set(theirs))}")
        for needed in ("estimators/native/_kernel.abi3.so", "cosim/run/textformat/_rows.abi3.so", "cosim/shipped/fmus/TwoMassPlant.fmu",
                       "cosim/shipped/scenarios/identify_recording.yaml", "cosim/shipped/scenarios/data/bench_log.csv"):
            if needed not in ours:
                sys.exit(f"the wheel lacks {needed}")
        run([sys.executable, "-m", "pip", "install", "-q", "auditwheel"])
        shown = run([sys.executable, "-m", "auditwheel", "show", wheel]).stdout
        if "manylinux" not in shown:
            sys.exit(f"auditwheel show: the wheel is not consistent with a manylinux tag:\n{shown}")
        print("auditwheel show: " + " ".join(shown.split()))

        venv = work / "venv"
        run([sys.executable, "-m", "venv", venv])
        run([venv / "bin" / "python", "-m", "pip", "install", "-q", wheel])
        bare = {"PATH": str(venv / "bin"), "HOME": str(work), "LANG": "C.UTF-8"}  # no cc, gcc, clang
        cosim = venv / "bin" / "cosim"
        for tool in ("cc", "gcc", "clang"):
            found = run([venv / "bin" / "python", "-c", f"import shutil; print(shutil.which({tool!r}))"], env=bare)
            assert found.stdout.strip() == "None", f"{tool} is on the bare PATH"

        failures = []
        for template, spec in TEMPLATES.items():
            folder = work / "user" / template
            run([cosim, "init", folder, "--template", template], env=bare, cwd=work)
            for name in spec.scenarios:
                installed = run([cosim, "run", name, "--out", "out_" + Path(name).stem, "--no-figures"], env=bare,
                                cwd=folder)
                if "native" not in (folder / ("out_" + Path(name).stem) / "run.json").read_text():
                    failures.append(f"{template}/{name}: the installed wheel did not use the native kernel")
                clone = work / "clone" / template / Path(name).stem
                run([sys.executable, "-m", "cosim.cli", "run", ROOT / "scenarios" / name, "--out", clone,
                     "--no-figures"], cwd=work)
                differ = same_results(folder / ("out_" + Path(name).stem), clone)
                failures += [f"{template}/{name}: {f} differs from the clone's" for f in differ]
                print(f"{template}/{name}: {installed.stdout.strip().splitlines()[-1]}")

        by_name = run([cosim, "run", "test4", "--out", work / "by_name", "--no-figures"], env=bare, cwd=work)
        print("cosim run test4: " + by_name.stdout.strip().splitlines()[-1])
        figures = run([cosim, "run", "test4", "--out", work / "with_figures"], env=bare, cwd=work)
        if not (work / "with_figures" / "figures" / "figure3.png").is_file():
            failures.append(f"cosim run test4 drew no figures: {figures.stdout}")
        build = run([cosim, "build-fmu", "--model", "TwoMassDrive.Plant", "--modelica-path", ROOT / "modelica",
                     "--output", work / "Plant.fmu"], env=bare, cwd=work, check=False)
        said = build.stderr.strip()
        if build.returncode != 2 or len(said.splitlines()) != 1 or not ("compiler" in said or "rumoca" in said):
            failures.append(f"cosim build-fmu without its tools: exit {build.returncode}, {said!r}")
        print(f"cosim build-fmu without a compiler: {said}")
        export = run([cosim, "export-estimator", "identify.yaml", "--output", work / "MNEKF.fmu"], env=bare,
                     cwd=work / "user" / "identify", check=False)
        said = export.stderr.strip()
        if export.returncode != 2 or len(said.splitlines()) != 1 or "C compiler" not in said:
            failures.append(f"cosim export-estimator --kind native without a compiler: exit {export.returncode}, "
                            f"{said!r}")
        print(f"cosim export-estimator without a compiler: {said}")
        # test4's estimator (changes off) is one the Python-driven FMU can hold: what is missing is pythonfmu
        python = run([cosim, "export-estimator", "test4", "--kind", "python", "--output", work / "py.fmu"],
                     env=bare, cwd=work, check=False)
        said = python.stderr.strip()
        if python.returncode != 2 or 'pip install "mnekf-cosim[export]"' not in said or "-e" in said.split():
            failures.append(f"cosim export-estimator --kind python without pythonfmu: exit {python.returncode}, "
                            f"{said!r} (expected the installed package's extra, not the clone's)")
        print(f"cosim export-estimator --kind python without pythonfmu: {said}")
        for failure in failures:
            print(f"FAILED: {failure}", file=sys.stderr)
        return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
