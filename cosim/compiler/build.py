"""Build an FMI 2.0 Co-Simulation FMU from a Modelica model: the `cosim build-fmu` command.

Pipeline: rumoca flattens the model (:mod:`.flat`), sympy sorts and solves it
(:mod:`.causalize`), the per-model C file and the XML are generated
(:mod:`.codegen`, :mod:`.model_description`), and fmpy's build tooling
compiles the single translation unit ``sources/all.c`` (generated model plus
the shared framework) into ``binaries/<platform>/``. The zip is written with
fixed timestamps and sorted entries so that a rebuild from the same source
gives the same archive contents.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from .causalize import causalize
from .codegen import build_layout, generate_model_c
from .errors import ModelError
from .flat import load_flat_model
from .fmi3 import model_description_xml3, refusals_c
from .model_description import FmuDescription, build_description_xml, model_description_xml
from .packaging import FRAMEWORK_DIR, FRAMEWORK_FILES, compile_binary, package_fmu, write_zip

FMI3_FILES = ("fmi3_adapter.c", "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
SOURCE_FILE = "all.c"
GUID_PLACEHOLDER = "@GUID@"


INTERFACES = ("cs", "me", "both")


@dataclass(frozen=True)
class BuildOptions:
    """What to build: the model, where its package lives, and the integrator step.

    ``internal_step`` is the RK4 step inside the FMU (s). Its default, 0.25 ms,
    is 20 sub-steps per 5 ms communication step and about 1/340 of the shaft
    resonance period (2*pi/75 rad/s at T2 = 0.5*T2N, the stiffest case).
    """

    model: str
    roots: tuple[Path, ...]
    output: Path
    identifier: str | None = None
    internal_step: float = 2.5e-4
    compile: bool = True
    interface: str = "cs"  # "cs", "me" (Model Exchange) or "both"
    fmi_version: int = 2  # 3: FMI 3.0 Co-Simulation (the FMI 2.0 framework under an adapter)

    def __post_init__(self):
        if not self.model or not all(part.isidentifier() for part in self.model.split(".")):
            raise ModelError(f"model name '{self.model}' is not a Modelica class name")
        if not (self.internal_step > 0):
            raise ModelError(f"internal step must be positive, got {self.internal_step}")
        if self.interface not in INTERFACES:
            raise ModelError(f"interface must be one of {', '.join(INTERFACES)}, got {self.interface!r}")
        if self.fmi_version not in (2, 3):
            raise ModelError(f"FMI version must be 2 or 3, got {self.fmi_version!r}")
        if self.fmi_version == 3 and self.interface != "cs":
            raise ModelError("an FMI 3.0 FMU is built for Co-Simulation only (--interface cs)")

    @property
    def interfaces(self) -> tuple[str, ...]:
        return ("me", "cs") if self.interface == "both" else (self.interface,)


def _model_file(model: str, roots: tuple[Path, ...]) -> Path:
    top = model.split(".")[0]
    for root in roots:
        for candidate in (Path(root) / top / "package.mo", Path(root) / f"{top}.mo"):
            if candidate.exists():
                return candidate
    raise ModelError(
        f"package '{top}' of model '{model}' not found under {', '.join(str(r) for r in roots)}"
    )


def _generation_tool() -> str:
    def version(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "unknown"

    return f"mnekf-cosim {version('mnekf-cosim')} (rumoca {version('rumoca')}, sympy {version('sympy')})"


def _refuse_switching_for_model_exchange(system, model: str) -> None:
    """A Model Exchange FMU is integrated by the importer's solver, which must be told where
    the right-hand side switches (event indicators, FMI 2.0 section 3.1). This exporter
    generates none, so a model whose equations switch (min/max of a limiter, abs, if) is not
    exported for Model Exchange: its solver would step across the corners unseen. The
    Co-Simulation FMU integrates them itself with its fixed RK4 step."""
    import sympy as sp

    switching = (sp.Min, sp.Max, sp.Piecewise, sp.Abs, sp.sign, sp.Heaviside, sp.floor, sp.ceiling)
    for symbol, expression in system.assignments:
        found = sorted({type(e).__name__.lower() for e in sp.preorder_traversal(expression) if isinstance(e, switching)})
        if found:
            raise ModelError(f"{model}: {symbol} switches ({', '.join(found)}); a Model Exchange FMU needs event "
                             "indicators there, which this exporter does not generate: build it for Co-Simulation "
                             "(--interface cs)")


def generate_sources(options: BuildOptions) -> dict[str, str]:
    """All text files of the FMU (path inside the zip -> content), binaries excluded."""
    model_file = _model_file(options.model, options.roots)
    flat = load_flat_model(model_file, options.model, list(options.roots))
    system = causalize(flat)
    if "me" in options.interfaces:
        _refuse_switching_for_model_exchange(system, options.model)
    layout = build_layout(system, options.internal_step)
    identifier = options.identifier or options.model.split(".")[0]
    if not identifier.isidentifier():
        raise ModelError(f"model identifier '{identifier}' is not a C identifier")

    model_c = generate_model_c(system, layout, GUID_PLACEHOLDER, identifier)
    description = model_description_xml(FmuDescription(
        model_name=options.model,
        identifier=identifier,
        guid=GUID_PLACEHOLDER,
        description=flat.description,
        generation_tool=_generation_tool(),
        layout=layout,
        experiment=flat.experiment,
        source_file=SOURCE_FILE,
        dependencies=system.dependencies(),
        interfaces=options.interfaces,
    ))
    # a Co-Simulation FMU needs no definition (the framework's default); others say what they provide
    defines = "" if options.interfaces == ("cs",) else "".join(
        f"#define MODEL_HAS_{i.upper()}\n" for i in options.interfaces)
    adapter = '#include "fmi3_adapter.c"\n#include "fmi3_refusals.c"\n' if options.fmi_version == 3 else ""
    files = {
        "sources/model.c": model_c,
        "sources/" + SOURCE_FILE: (
            "/* The FMU's single translation unit: the generated model, then the shared framework. */\n"
            + defines + '#include "model.c"\n#include "fmi2_framework.c"\n' + adapter
        ),
        "sources/buildDescription.xml": build_description_xml(identifier, SOURCE_FILE),
    }
    for name in FRAMEWORK_FILES + (FMI3_FILES if options.fmi_version == 3 else ()):
        files["sources/" + name] = (FRAMEWORK_DIR / name).read_text(encoding="utf-8")
    if options.fmi_version == 3:
        files["sources/fmi3_refusals.c"] = refusals_c()
        description = model_description_xml3(description)
    top = options.model.split(".")[0]
    package_dir = model_file.parent if model_file.name == "package.mo" else None
    if package_dir is not None:
        for path in sorted(package_dir.rglob("*")):
            if path.is_file() and (path.suffix == ".mo" or path.name == "package.order"):
                relative = path.relative_to(package_dir.parent).as_posix()
                files[f"resources/modelica/{relative}"] = path.read_text(encoding="utf-8")
    else:
        files[f"resources/modelica/{top}.mo"] = model_file.read_text(encoding="utf-8")

    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(name.encode())
        digest.update(files[name].encode())
    digest.update(description.encode())
    guid = "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=4)) + "}"
    files = {name: text.replace(GUID_PLACEHOLDER, guid) for name, text in files.items()}
    files["modelDescription.xml"] = description.replace(GUID_PLACEHOLDER, guid)
    return files


def build_fmu(options: BuildOptions) -> Path:
    """Generate, compile and zip the FMU; returns the path of the written ``.fmu``."""
    return package_fmu(generate_sources(options), Path(options.output), options.compile)


def recompile_fmu(fmu: Path, output: Path) -> Path:
    """Recompile an FMU from its own ``sources/`` (as `fmpy compile` does) into ``output``."""
    with tempfile.TemporaryDirectory() as work:
        unzipdir = Path(work) / "fmu"
        with zipfile.ZipFile(fmu) as archive:
            archive.extractall(unzipdir)
        shutil.rmtree(unzipdir / "binaries", ignore_errors=True)
        compile_binary(unzipdir)
        write_zip(unzipdir, output)
    return output
