"""The scenario templates and prebuilt FMUs that ship with the package.

From a clone they are the repository's ``scenarios/`` and ``fmus/``; an installed wheel
carries the same two folders as package data (``cosim/shipped/scenarios``,
``cosim/shipped/fmus``, see ``pyproject.toml``), in the same layout, so that a template's
relative paths (``../fmus/TwoMassPlant.fmu``) hold in both.

:func:`find_scenario` lets ``cosim run test4`` name a shipped template;
:func:`init_folder` (``cosim init``) copies a template with what it needs into a working
folder of the user's.
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path


def shipped_root() -> Path:
    """The folder holding ``scenarios/`` and ``fmus/``: the clone's root, else this package."""
    clone = Path(__file__).resolve().parents[2]
    if (clone / "scenarios").is_dir() and (clone / "fmus").is_dir() and (clone / "pyproject.toml").is_file():
        return clone
    return Path(__file__).resolve().parent


def install_extra(extra: str) -> str:
    """The command that installs the optional dependencies ``extra``: from the clone, or of the
    installed package."""
    clone = shipped_root() != Path(__file__).resolve().parent
    return f"pip install -e \".[{extra}]\"" if clone else f"pip install \"mnekf-cosim[{extra}]\""


def scenarios_dir() -> Path:
    return shipped_root() / "scenarios"


def shipped_scenarios() -> list[str]:
    """The names of the shipped scenarios (``test4``, ``identify``, ``paper/test1_slow`` ...)."""
    root = scenarios_dir()
    return sorted(str(p.relative_to(root).with_suffix("")) for p in root.rglob("*.yaml"))


def find_scenario(name: str | Path) -> Path:
    """``name`` as a path when it exists; else the shipped scenario of that name (``test4``,
    ``test4.yaml``, ``scenarios/test4.yaml``); else ``name`` unchanged, for the loader to say
    that it does not exist."""
    path = Path(name)
    if path.exists():
        return path
    text = str(name).removeprefix("scenarios/")
    candidate = scenarios_dir() / (text if text.endswith((".yaml", ".yml")) else f"{text}.yaml")
    return candidate if candidate.is_file() else path


def not_found(name: str | Path) -> str:
    """Why ``name`` names no scenario: no such file and no shipped scenario, with the closest
    shipped names."""
    import difflib

    names = shipped_scenarios()
    close = difflib.get_close_matches(Path(name).stem if str(name).endswith(".yaml") else str(name), names, n=3)
    hint = f" (did you mean {' or '.join(close)}?)" if close else ""
    return f"{name}: no such file, nor a shipped scenario{hint}; shipped: {', '.join(names)}"


@dataclass(frozen=True)
class Template:
    """A working folder's content: scenario files, and the files they read (FMUs, logs)."""

    scenarios: tuple[str, ...]  # relative to scenarios/
    files: tuple[str, ...]  # relative to the shipped root, copied to the folder's top level
    purpose: str


TEMPLATES = {
    "identify": Template(("identify.yaml",), ("fmus/TwoMassPlant.fmu", "fmus/TwoMassController.fmu"),
                         "identify T2 of a simulated drive: our plant and sampled state controller FMUs"),
    "identify_recording": Template(("identify_recording.yaml",), ("scenarios/data/bench_log.csv",),
                                   "identify T2 from a recorded bench log (CSV or MAT)"),
    "bench": Template(("bench.yaml",), ("fmus/TwoMassBench.fmu", "fmus/TwoMassController.fmu"),
                      "identify T2 on a bench-like drive: a current loop, friction, backlash, ripple and an "
                      "encoder read a sample late"),
    "vendor": Template(("vendor_si.yaml",), ("fmus/SITwoInertias.fmu", "fmus/TwoMassController.fmu"),
                       "a vendor's plant FMU in SI units, mapped onto the per-unit drive"),
    "adaptive": Template(("adaptive.yaml", "adaptive_unannounced.yaml"),
                         ("fmus/TwoMassPlant.fmu", "fmus/AdaptiveController.fmu"),
                         "the adaptive drive: the estimator retunes the speed controller (changes announced, "
                         "and not)"),
    "paper": Template(("test1.yaml", "test2.yaml", "test3.yaml", "test4.yaml"),
                      ("fmus/TwoMassPlant.fmu", "fmus/TwoMassController.fmu"),
                      "the paper's tests 1-4 with the identification settings"),
}

# A template's references to the shipped layout, and what they become in a working folder
# (everything at its top level: fmus/ beside the scenario, the log in data/).
_REFERENCES = (("../fmus/", "fmus/"),)


class InitError(Exception):
    """A working folder cannot be written; the message says why."""


def init_folder(folder: Path, template: str) -> list[Path]:
    """Write ``template``'s scenarios, the files they read and a README into ``folder``;
    returns the files written. Refuses to replace any file that is there already."""
    if template not in TEMPLATES:
        raise InitError(f"--template: expected one of {', '.join(TEMPLATES)}, got {template!r}")
    if folder.exists() and not folder.is_dir():
        raise InitError(f"{folder}: expected a folder to write the template into, it is a file")
    spec, root = TEMPLATES[template], shipped_root()
    plan: dict[Path, Path | str] = {}
    for name in spec.scenarios:
        text = (root / "scenarios" / name).read_text()
        for old, new in _REFERENCES:
            text = text.replace(old, new)
        plan[folder / name] = text
    for relative in spec.files:
        target = folder / (relative.removeprefix("scenarios/"))
        plan[target] = root / relative
    plan[folder / "README.md"] = _readme(template, spec)
    existing = [str(path) for path in plan if path.exists()]
    if existing:
        raise InitError(f"{folder}: would replace {', '.join(existing)}; choose an empty or new folder")
    written: list[Path] = []
    for target, source in plan.items():
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(source, Path):
                shutil.copyfile(source, target)
            else:
                target.write_text(source)
        except OSError as exc:
            kept = f"; written before it: {', '.join(map(str, written))}" if written else ""
            raise InitError(f"{target}: cannot be written ({exc.strerror or exc}){kept}") from None
        written.append(target)
    return written


def _readme(template: str, spec: Template) -> str:
    first = spec.scenarios[0]
    scenario_comments = (scenarios_dir() / first).read_text().splitlines()
    header = [re.sub(r"^# ?", "", line) for line in scenario_comments if line.startswith("#")]
    lines = [
        f"# {template}: {spec.purpose}",
        "",
        "Written by `cosim init`. Run it with",
        "",
        *[f"    cosim run {name}" for name in spec.scenarios],
        "",
        "(results in `results/<scenario name>/`; `cosim check FILE` resolves every mapping without running).",
        "",
        f"What `{first}` says about itself and what to change:",
        "",
        *[f"    {line}" if line else "" for line in header],
        "",
        "Other templates: `cosim init FOLDER --template NAME`, NAME one of "
        + ", ".join(f"`{name}` ({t.purpose})" for name, t in TEMPLATES.items()) + ".",
        "",
    ]
    return "\n".join(lines)
