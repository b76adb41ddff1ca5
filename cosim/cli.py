"""The `cosim` command line.

Every sub-command turns the project's own errors into one line on stderr and
exit status 2; a Python traceback reaching the user is a bug.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from pathlib import Path

from .written import foreign_file

# The FMUs checked in under fmus/: (Modelica class, model identifier = file name).
PROJECT_FMUS = (
    ("TwoMassDrive.Drive", "TwoMassDrive"),
    ("TwoMassDrive.Plant", "TwoMassPlant"),
    ("TwoMassDrive.BenchPlant", "TwoMassBench"),
    ("TwoMassDrive.StateController", "TwoMassController"),
    ("TwoMassDrive.PIController", "TwoMassPI"),
    ("TwoMassDrive.AdaptiveStateController", "AdaptiveController"),
    ("TwoMassDrive.AdaptiveDrive", "AdaptiveDrive"),
    ("SIDrive.TwoInertias", "SITwoInertias"),
)


class UserError(Exception):
    """An error caused by the user's input, reported as one line without a traceback."""


def scenario_path(name: str) -> Path:
    """A scenario argument: a file, or a shipped scenario's name; else a one-line error."""
    from .shipped import not_found

    path = project_path(name)
    if path.is_file() or name == "-" or os.path.lexists(path):
        return path  # a folder, a device, a looping link: the loader says which
    raise UserError(not_found(name))


def project_path(relative: str) -> Path:
    """``relative`` from the working directory, or else from the shipped templates (a clone's
    root or the installed package, :mod:`cosim.shipped`), so that a default such as
    ``scenarios/test1.yaml`` works from any directory, and a bare name (``test4``) names a
    shipped scenario."""
    from .shipped import find_scenario, shipped_root

    path = Path(relative)
    if path.exists():
        return path
    shipped = shipped_root() / relative
    return shipped if shipped.exists() else find_scenario(relative)


def _build_fmu(args: argparse.Namespace) -> int:
    import importlib.util

    from .compiler.packaging import missing_build_tools

    # said before any work: an installed wheel has neither the modelica extra nor, maybe, a compiler
    absent = [name for name in ("rumoca", "sympy") if importlib.util.find_spec(name) is None]
    if absent:
        raise UserError(f"rebuilding FMUs needs the modelica extra ({', '.join(absent)} not installed): "
                        "pip install 'mnekf-cosim[modelica]'; the prebuilt FMUs need nothing")
    missing = missing_build_tools()
    if missing:
        raise UserError(f"rebuilding FMUs needs CMake and a C compiler; not on PATH: {' and '.join(missing)} "
                        "(Debian: apt-get install cmake gcc); the prebuilt FMUs need neither")
    from .compiler import BuildOptions, ModelError, build_fmu

    roots = tuple(Path(p) for p in args.modelica_path)
    for root in roots:
        if not root.is_dir():
            raise UserError(
                f"Modelica path '{root}' is not a directory (run from the project root or pass --modelica-path)"
            )
    if args.model is None:
        if args.output or args.identifier:
            raise UserError("--output and --identifier need --model (without it, all project FMUs are rebuilt)")
        targets = [(model, identifier, Path("fmus") / f"{identifier}.fmu") for model, identifier in PROJECT_FMUS]
    else:
        identifier = args.identifier or args.model.split(".")[0]
        targets = [(args.model, identifier, Path(args.output) if args.output else Path("fmus") / f"{identifier}.fmu")]
    for model, identifier, output in targets:
        if foreign_file(output):
            raise UserError(f"--output {output}: the file is there and cosim did not write it; choose another name or "
                            "move it away")
        try:
            options = BuildOptions(model=model, roots=roots, output=output, identifier=identifier,
                                   internal_step=args.internal_step, interface=args.interface,
                                   fmi_version=args.fmi_version)
            path = build_fmu(options)
        except ModelError as exc:
            raise UserError(exc.one_line()) from None
        except OSError as exc:
            raise UserError(f"--output {output}: cannot be written ({exc.strerror or exc})") from None
        print(f"built {path} from {model}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from .run.figures import FigureProcess

    # started before the run's own imports: the second process imports matplotlib while
    # this one loads the scenario and steps the FMUs (ended unused if no figures are drawn)
    figures = None if args.no_figures else FigureProcess.started()
    try:
        from .run import ResultsFolderError, run_scenario
        from .scenario import ScenarioError

        try:
            result = run_scenario(scenario_path(args.scenario), args.set or [], out=args.out,
                                  figures=False if args.no_figures else None, force=args.force, figure_process=figures)
        except (ScenarioError, ResultsFolderError) as exc:  # (a BindingError is one)
            raise UserError(str(exc)) from None
    finally:
        if figures is not None:
            figures.cancel()
    print(result.table())
    result.warn()
    print(result.summary())
    return 0 if result.complete else 1


def _info(args: argparse.Namespace) -> int:
    from .fmi import PlantError
    from .fmi.info import fmu_summary
    from .shipped import find_scenario

    path = Path(args.fmu)
    if path.is_dir():
        raise UserError(f"{args.fmu}: expected an FMU file, this is a folder")
    if path.suffix.lower() in (".yaml", ".yml") or (not path.exists() and find_scenario(args.fmu) != path):
        raise UserError(f"{args.fmu}: a scenario, not an FMU; `cosim check {args.fmu}` resolves its FMUs' "
                        "variables, `cosim info FILE.fmu` describes one")
    try:
        print(fmu_summary(path))
    except PlantError as exc:
        raise UserError(str(exc)) from None
    return 0


def _check(args: argparse.Namespace) -> int:
    from .run.check import check_scenario
    from .scenario import ScenarioError

    try:
        problems = check_scenario(scenario_path(args.scenario), args.set or [])
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    for problem in problems:
        print(problem)
    if problems:
        print(f"{args.scenario}: {len(problems)} problem{'s' if len(problems) > 1 else ''}", file=sys.stderr)
        return 1
    print(f"{args.scenario}: every mapping resolves")
    return 0


def _paper_tests(args: argparse.Namespace) -> int:
    from .studies.paper import run_paper_tests
    from .scenario import ScenarioError

    try:
        out = args.out or ("results/paper-tests" if args.variant == "identification" else "results/paper-tests-slow")
        run_paper_tests(project_path(args.scenarios), Path(out), variant=args.variant)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    except RuntimeError as exc:
        raise UserError(str(exc)) from None
    return 0


def _adaptive(args: argparse.Namespace) -> int:
    from .studies.adaptive import run_adaptive, table
    from .scenario import ScenarioError

    try:
        summary = run_adaptive(project_path(args.scenario), Path(args.out))
    except (ScenarioError, RuntimeError) as exc:
        raise UserError(str(exc)) from None
    print(f"== Table 8's layout: each run against the ideal run and its estimator's own errors "
          f"(δ: relative to the {summary['reference']} run)")
    print(table(summary))
    print(f"table8.csv, adaptive.json and figure8.png written to {args.out}")
    return 0


def _claims(args: argparse.Namespace) -> int:
    from .scenario import ScenarioError
    from .studies.claims_search import lines, search
    from .studies.study import load_study
    from .studies.sweep import SweepError, run_sweep

    path = project_path(args.study)
    try:
        study, _ = load_study(path)
        if study.report != "claims":
            raise UserError(f"{path}: report: expected 'claims' (a claims study), got {study.report!r}")
        result = run_sweep(path, out=args.out, scheduler=args.scheduler, workers=args.workers)
    except (ScenarioError, SweepError) as exc:
        raise UserError(str(exc)) from None
    print(f"{study.name}: {result.total} cases, {result.skipped} already done, {result.executed} run "
          f"({result.failed} failed) in {result.wall_time:.2f} s; {result.detail}")
    _claims_report(study, path, result)
    if args.search:
        print(f"== searching the settings ({args.budget} generations of differential evolution each)")
        for line in lines(search(path.resolve().parent / study.base, result.folder, budget=args.budget)):
            print(line)
        print(f"search.json and the best settings as scenario files written to {result.folder}")
    return 0 if result.failed == 0 else 1


def _count(name: str, minimum: int):
    """An argparse type: a whole number >= ``minimum``, else a one-line error naming ``name``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a number >= {minimum}, got {value}")
        return value
    parse.__name__ = name
    return parse


def _sweep(args: argparse.Namespace) -> int:
    from .second_process import SecondProcess
    from .studies.study import load_study
    from .studies.sweep import SweepError, run_sweep
    from .scenario import ScenarioError

    reporter = None
    try:
        try:
            study, _ = load_study(project_path(args.study))
            # the Figure-5 report's process imports pandas and matplotlib while the sweep runs
            reporter = SecondProcess.started("cosim.studies.figure5") if study.report == "figure5" else None
            result = run_sweep(project_path(args.study), out=args.out, scheduler=args.scheduler, workers=args.workers,
                               limit=args.limit)
        except (ScenarioError, SweepError) as exc:
            raise UserError(str(exc)) from None
        return _sweep_report(study, args.study, result, reporter)
    finally:
        if reporter is not None:
            reporter.cancel()


def _figure5_verdicts(folder: Path, formats, cases: tuple[int, int], reporter) -> list[dict]:
    """The Figure-5 report of a sweep's folder, by ``reporter`` (a started second process) where
    there is one, else here; its verdicts on the paper's claims."""
    if reporter is None:
        from .studies.figure5 import report

        return report(folder, formats=formats, cases=cases)["claims"]
    from .second_process import SecondProcessError

    reporter.submit({"folder": str(folder), "formats": list(formats), "cases": list(cases)})
    try:
        return reporter.result()["claims"]
    except SecondProcessError as exc:
        raise UserError(f"{folder}: the sweep's report could not be written: {exc}") from None


def _sweep_report(study, study_path, result, reporter) -> int:
    print(f"{study.name}: {result.total} cases, {result.skipped} already done, {result.executed} run "
          f"({result.failed} failed) in {result.wall_time:.2f} s; {result.detail}")
    print(f"results: {result.results}")
    if study.report == "figure5" and result.executed + result.skipped > 0:
        finished = result.skipped + result.executed - result.failed
        partial = finished < result.total
        verdicts = _figure5_verdicts(result.folder, study.outputs.figure_formats, (finished, result.total), reporter)
        if partial:
            print(f"PARTIAL: {finished} of {result.total} cases finished; the verdicts below cover those only")
        for verdict in verdicts:
            state = "holds" if verdict["holds"] else "does not hold"
            print(f"{state}{' (partial)' if partial else ''}: {verdict['claim']} ({verdict['evidence']})")
        print(f"Figure 5 and the error matrices written to {result.folder}")
    if study.report == "claims" and result.executed + result.skipped > 0:
        _claims_report(study, study_path, result)
    return 0 if result.failed == 0 else 1


def _claims_report(study, study_path, result) -> dict:
    from .studies.claims import ClaimsError, lines, study_report

    finished = result.skipped + result.executed - result.failed
    try:
        summary = study_report(study_path, result.folder)
    except ClaimsError as exc:
        raise UserError(f"{study_path}: {exc}") from None
    if finished < result.total:
        print(f"PARTIAL: {finished} of {result.total} cases finished; the fractions below cover those only")
    for line in lines(summary):
        print(line)
    print(f"claims_map.json, claims_map.csv and claims_map.png written to {result.folder}")
    return summary


def _design(args: argparse.Namespace) -> int:
    from .scenario import ScenarioError
    from .studies.design import DesignError, DesignRequest, design
    from .studies.sweep import SweepError

    low, high = args.interval
    if not 0 < low < high:
        raise UserError(f"--interval: expected 0 < LOW < HIGH (multiples of T2N), got {low} {high}")
    if not 0 < args.max_error < math.inf:  # written so that NaN is refused too
        raise UserError(f"--max-error: expected a positive, finite T2 error, got {args.max_error}")
    if args.grid < 2:
        raise UserError(f"--grid: expected at least 2 true T2 values (both ends of --interval), got {args.grid}")
    sweep_csv = Path(args.sweep) if args.sweep else None
    if sweep_csv is not None and not sweep_csv.exists():
        raise UserError(f"--sweep: {sweep_csv} not found")
    try:
        result = design(DesignRequest(
            out=Path(args.out), base=project_path(args.base), low=low, high=high, max_error=args.max_error,
            max_filters=args.max_filters, max_us=args.max_us, sweep_csv=sweep_csv,
            search_up_to=args.search_up_to, grid=args.grid, workers=args.workers, scheduler=args.scheduler,
        ))
    except (ScenarioError, DesignError, SweepError) as exc:
        raise UserError(str(exc)) from None
    print(result["table"])
    choice = result["choice"]
    if choice is None:
        print(f"no recommendation: {result['reason']}")
        return 1
    print(f"recommended: n = {choice.n}, initial T2 = {', '.join(f'{v:g}' for v in choice.initial)} x T2N "
          f"(mean ΔT2 {choice.mean_error:.3f}, {choice.cost_us:.0f} µs per step): {result['reason']}")
    print(f"trade-off figure and design.json written to {args.out}")
    return 0 if choice.meets_error else 1  # the requirement is not met: say so in the status too


def _exporting(args: argparse.Namespace, export) -> int:
    """Run ``export(scenario, document)`` with its errors as one line each."""
    from .compiler import ModelError
    from .export import ExportError
    from .scenario import ScenarioError, load_scenario

    suffix = ".ssp" if args.command == "export-ssp" else ".fmu"
    output = Path(args.output)
    folder = getattr(args, "kind", None) == "embedded"  # C sources into a folder (export.embedded checks it)
    if not args.output.strip():
        raise UserError(f"-o {args.output!r}: expected the {'folder' if folder else suffix + ' file'} to write")
    if not folder and (output.suffix.lower() != suffix or output.is_dir()):
        raise UserError(f"-o {args.output!r}: expected the {suffix} file to write (a name ending in {suffix}"
                        f"{', not a folder' if output.is_dir() else ''})")
    if not folder and foreign_file(output):
        raise UserError(f"-o {args.output}: the file is there and cosim did not write it; choose another name or "
                        "move it away")
    try:
        scenario, document = load_scenario(scenario_path(args.scenario))
        path = export(scenario, document)
    except (ScenarioError, ExportError) as exc:
        raise UserError(str(exc)) from None
    except ModelError as exc:
        raise UserError(exc.one_line()) from None
    except OSError as exc:
        raise UserError(f"-o {args.output}: {exc.strerror or exc}") from None
    what = {"export-estimator": f"{scenario.name}'s {args.kind} estimator "
                                + (f"in C ({args.precision}), for a controller" if folder else "FMU"),
            "export-ssp": f"the system of {scenario.name} with its {args.kind} estimator FMU",
            "export-system": f"{scenario.name} as one {args.kind} FMU"}[args.command]
    print(f"wrote {path}: {what}")
    return 0


def _export_estimator(args: argparse.Namespace) -> int:
    from .export import export_estimator

    return _exporting(args, lambda scenario, _: export_estimator(scenario, args.estimator, args.kind, Path(args.output),
                                                                 args.precision))


def _export_system(args: argparse.Namespace) -> int:
    if args.kind == "container":
        from .export.container import export_container

        return _exporting(args, lambda scenario, document: export_container(scenario, document, args.estimator,
                                                                            Path(args.output)))
    from .export.system_fmu import export_system

    return _exporting(args, lambda scenario, document: export_system(scenario, document, args.external or [],
                                                                     Path(args.output)))


def _export_ssp(args: argparse.Namespace) -> int:
    from .export.ssp import export_ssp

    return _exporting(args, lambda scenario, document: export_ssp(scenario, document, args.estimator, args.kind,
                                                                  Path(args.output)))


def _init(args: argparse.Namespace) -> int:
    from .shipped import TEMPLATES, InitError, init_folder

    if not args.folder.strip():  # Path("") is the current folder
        raise UserError(f"folder {args.folder!r}: expected the name of the folder to write (. for this one)")
    try:
        written = init_folder(Path(args.folder), args.template)
    except InitError as exc:
        raise UserError(str(exc)) from None
    scenarios = [p for p in written if p.suffix == ".yaml"]
    print(f"wrote {len(written)} files into {args.folder}: {TEMPLATES[args.template].purpose}")
    for path in scenarios:
        print(f"    cosim run {path}")
    return 0


def _add_init(commands) -> None:
    from .shipped import TEMPLATES

    init = commands.add_parser(
        "init",
        help="write a working folder from a shipped template",
        description="Copy a scenario template with the FMUs or the bench log it needs, and a README of what to "
        "change, into a new folder (no file there is replaced). Templates: "
        + "; ".join(f"{name}: {t.purpose}" for name, t in TEMPLATES.items()) + ".",
    )
    init.add_argument("folder", help="the folder to write (created; it may exist but not hold the files)")
    init.add_argument("--template", default="identify", choices=list(TEMPLATES), help="default %(default)s")
    init.set_defaults(handler=_init)


def _add_build_fmu(commands) -> None:
    """``cosim build-fmu``."""
    build = commands.add_parser(
        "build-fmu",
        help="build an FMU from a Modelica model: FMI 2.0 (Co-Simulation, Model Exchange or both) "
             "or FMI 3.0 Co-Simulation",
        description=(
            "Flatten a Modelica model with rumoca, generate C with sympy and compile it with "
            "fmpy's build tooling: FMI 2.0 Co-Simulation by default, --interface me|both for Model Exchange, "
            "--fmi-version 3 for FMI 3.0 Co-Simulation. Without --model: rebuild the project's FMUs in "
            "fmus/ from modelica/."
        ),
    )
    build.add_argument("--model", help="Modelica class (default: all project FMUs)")
    build.add_argument(
        "--modelica-path",
        action="append",
        default=None,
        metavar="DIR",
        help="directory holding the top-level package (repeatable; default modelica)",
    )
    build.add_argument("--output", "-o", help="FMU file to write (default fmus/<Package>.fmu; a file there is "
                                              "replaced only if cosim wrote it)")
    build.add_argument("--identifier", help="FMI model identifier (default: the top-level package name)")
    build.add_argument(
        "--internal-step",
        type=float,
        default=2.5e-4,
        metavar="SECONDS",
        help="step of the FMU's internal RK4 integrator (default %(default)s s)",
    )
    build.add_argument("--interface", choices=("cs", "me", "both"), default="cs",
                       help="cs: Co-Simulation (default, the project's FMUs), me: Model Exchange (the importer "
                            "integrates), both")
    build.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                       help="2 (default, the project's FMUs) or 3: FMI 3.0 Co-Simulation")
    build.set_defaults(handler=_build_fmu)


def _add_run(commands) -> None:
    """``cosim run``."""
    run = commands.add_parser(
        "run",
        help="run a scenario file",
        description="Co-simulate a scenario: plant FMU (or recording), signals, noise, estimators; "
        "write timeseries, metrics and figures, print the Table-2-style table.",
    )
    run.add_argument("scenario", help="scenario YAML file, or a shipped template's name (test4, identify, ...)")
    run.add_argument("--out", help="results folder (default results/<scenario name>/)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario key, e.g. --set estimators[0].gamma=2e5 (repeatable)")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.add_argument("--force", action="store_true",
                     help="replace --out even when it holds files that are not a results folder")
    run.set_defaults(handler=_run)


def _add_check(commands) -> None:
    """``cosim check``."""
    check = commands.add_parser(
        "check",
        help="resolve a scenario's FMUs and mappings without running it",
        description="Check every FMU, variable, causality, unit, bus name and connection of a scenario against "
        "the FMUs' model descriptions, without instantiating anything; list every problem at once.",
    )
    check.add_argument("scenario", help="scenario YAML file, or a shipped template's name")
    check.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key (repeatable)")
    check.set_defaults(handler=_check)


def _add_info(commands) -> None:
    """``cosim info``."""
    info = commands.add_parser(
        "info",
        help="show an FMU's variables, interfaces and platforms",
        description="Print what an FMU offers for a scenario's mapping: FMI version, interfaces, platforms, "
        "default experiment, and every variable with its causality, variability, type, unit and start value.",
    )
    info.add_argument("fmu", help="FMU file")
    info.set_defaults(handler=_info)


def _add_paper_tests(commands) -> None:
    """``cosim paper-tests``."""
    paper = commands.add_parser(
        "paper-tests",
        help="run the paper's tests 1-4 and print Table 4",
        description="Run scenarios/test1.yaml ... test4.yaml, print their tables and Table 4 "
        "(tests 2-4 relative to test 1), draw Figure 4, write the claims' verdicts.",
    )
    paper.add_argument("--scenarios", default="scenarios", help="folder with test1.yaml ... test4.yaml")
    paper.add_argument("--variant", choices=("identification", "slow"), default="identification",
                       help="identification: test1.yaml ... (default); slow: paper/test1_slow.yaml ..., the "
                            "slow filters under which the paper's Table 2 ordering shows")
    paper.add_argument("--out", default=None, help="results folder (default results/paper-tests, "
                                                   "results/paper-tests-slow for --variant slow)")
    paper.set_defaults(handler=_paper_tests)


def _add_adaptive(commands) -> None:
    """``cosim adaptive``."""
    adaptive = commands.add_parser(
        "adaptive",
        help="run the adaptive drive (the paper's Section 6) with its variants",
        description="Run an adaptive-drive scenario (an estimator feeding a controller FMU) as written and "
        "as variants: single NEKFs in the loop, the ideal controller (true T2 and states), the fixed one "
        "(T2 held at T2N); print Table 8's layout, write table8.csv, adaptive.json and figure8.png.",
    )
    adaptive.add_argument("scenario", nargs="?", default="scenarios/adaptive.yaml",
                          help="scenario file (default scenarios/adaptive.yaml)")
    adaptive.add_argument("--out", default="results/adaptive", help="results folder (default results/adaptive)")
    adaptive.set_defaults(handler=_adaptive)


def _add_claims(commands) -> None:
    """``cosim claims``."""
    claims = commands.add_parser(
        "claims",
        help="map where the paper's claims hold over the settings it does not state",
        description="Run a claims study (report: claims) on Dask, print in how many cases each of the "
        "paper's claims holds, write claims_map.json/.csv/.png, then search for the settings where all "
        "claims hold at once and for those closest to the paper's numbers.",
    )
    claims.add_argument("study", nargs="?", default="scenarios/claims.yaml",
                        help="claims study file (default scenarios/claims.yaml)")
    claims.add_argument("--out", help="results folder (default results/<study name>/)")
    claims.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler: its address or scheduler file")
    claims.add_argument("--workers", type=_count("workers", 0), help="worker processes of the local cluster")
    claims.add_argument("--no-search", dest="search", action="store_false", help="the map only, no searches")
    claims.add_argument("--budget", type=_count("budget", 1), default=12,
                        help="generations of differential evolution per search (default 12)")
    claims.set_defaults(handler=_claims)


def _add_sweep(commands) -> None:
    """``cosim sweep``."""
    sweep = commands.add_parser(
        "sweep",
        help="run a study (a base scenario and axes) on Dask",
        description="Expand a study into cases and run them on a Dask cluster; results stream to "
        "OUT/sweep.csv (Parquet parts in OUT/sweep/ above 100,000 cases: outputs.results), a rerun resumes.",
    )
    sweep.add_argument("study", help="study YAML file")
    sweep.add_argument("--out", help="results folder (default results/<study name>/)")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786, or the "
                       "scheduler file dask scheduler --scheduler-file wrote")
    sweep.add_argument("--workers", type=_count("workers", 0), help="worker processes of the local cluster (default: one per core, "
                       "or serial when the study is smaller than a cluster's start-up; 0: serial)")
    sweep.add_argument("--limit", type=_count("limit", 1), help="run at most this many of the missing cases, then stop")
    sweep.set_defaults(handler=_sweep)


def _add_design(commands) -> None:
    """``cosim design``."""
    plan = commands.add_parser(
        "design",
        help="recommend the number of internal filters and their initial T2",
        description="Run (or read) the extended sweep over a T2 interval and recommend the smallest n "
        "that meets the required identification error within the budget.",
    )
    plan.add_argument("--interval", nargs=2, type=float, default=[0.5, 6.5], metavar=("LOW", "HIGH"),
                      help="where T2 may lie, in multiples of T2N (default 0.5 6.5)")
    plan.add_argument("--max-error", type=float, required=True, help="required mean ΔT2 (in T2N) over the interval")
    plan.add_argument("--max-filters", type=int, help="budget: at most this many filters")
    plan.add_argument("--max-us", type=float, help="budget: at most this many µs per MNEKF step (measured here)")
    plan.add_argument("--sweep", help="read this sweep.csv (or sweep/ folder of Parquet parts) instead of running the sweep")
    plan.add_argument("--base", default="scenarios/test1.yaml", help="base scenario (default %(default)s)")
    plan.add_argument("--search-up-to", type=int, default=6, help="largest n to try (default %(default)s)")
    plan.add_argument("--grid", type=int, default=25,
                      help="true T2 values over the interval, at least 2 (default %(default)s)")
    plan.add_argument("--workers", type=_count("workers", 0), help="local Dask workers (default: cores; 0: serial)")
    plan.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler: its address or scheduler file")
    plan.add_argument("--out", default="results/design", help="output folder (default %(default)s)")
    plan.set_defaults(handler=_design)


def _add_export_estimator(commands) -> None:
    """``cosim export-estimator``."""
    export = commands.add_parser(
        "export-estimator",
        help="write a scenario's estimator as an FMI 2.0 Co-Simulation FMU, or as C for a controller",
        description="The scenario's NEKF/MNEKF as an FMU for other FMI tools: 'native' (the C kernel over the "
        "project's FMI framework, no Python at run time) or 'python' (pythonfmu, this package's estimator); or "
        "'embedded': C sources for a drive's controller (static storage, one init/step/read API), in the number "
        "type --precision names.",
    )
    export.add_argument("scenario", help="scenario YAML file")
    export.add_argument("--estimator", help="the estimator's name (default: the scenario's first)")
    export.add_argument("--kind", choices=("native", "python", "embedded"), default="native",
                        help="default %(default)s")
    export.add_argument("--precision", choices=("float", "double"),
                        help="embedded only: float (a single-precision FPU, e.g. Cortex-M4F) or double")
    export.add_argument("-o", "--output", required=True,
                        help="FMU file to write (a file there is replaced only if cosim wrote it); with --kind "
                             "embedded the folder (new, empty, or an earlier export)")
    export.set_defaults(handler=_export_estimator)


def _add_export_ssp(commands) -> None:
    """``cosim export-ssp``."""
    ssp = commands.add_parser(
        "export-ssp",
        help="write a scenario's FMUs and its estimator FMU as an SSP 1.0 system",
        description="The coupled system (the scenario's FMUs, its estimator as an FMU, their connections, the "
        "parameter values, a fixed-step default experiment) as an SSP archive for OSP libcosim, Vico ecos, fmpy.",
    )
    ssp.add_argument("scenario", help="scenario YAML file (its signals must be constant)")
    ssp.add_argument("--estimator", help="the estimator's name (default: the scenario's first)")
    ssp.add_argument("--kind", choices=("native", "python"), default="native", help="default %(default)s")
    ssp.add_argument("-o", "--output", required=True,
                        help="SSP file to write (a file there is replaced only if cosim wrote it)")
    ssp.set_defaults(handler=_export_ssp)


def _add_export_system(commands) -> None:
    """``cosim export-system``."""
    system = commands.add_parser(
        "export-system",
        help="write the whole co-simulation (FMUs, signals, noise, estimators) as one FMU",
        description="'python' (default): a pythonfmu FMU that runs our master, the scenario and its FMUs in its "
        "resources, external signals as inputs. 'container': fmpy's container FMU around the plant FMU and the "
        "native estimator FMU, no Python in the host.",
    )
    system.add_argument("scenario", help="scenario YAML file")
    system.add_argument("--external", action="append", metavar="SIGNAL",
                        help="a signal the host sets, as an input (repeatable; or type: external in the scenario)")
    system.add_argument("--kind", choices=("python", "container"), default="python", help="default %(default)s")
    system.add_argument("--estimator", help="container: the estimator's name (default: the scenario's first)")
    system.add_argument("-o", "--output", required=True,
                        help="FMU file to write (a file there is replaced only if cosim wrote it)")
    system.set_defaults(handler=_export_system)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command, assembled from one small function each."""
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulation of two-mass drive FMUs with NEKF/MNEKF estimators.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_init, _add_build_fmu, _add_run, _add_check, _add_info, _add_paper_tests, _add_adaptive, _add_claims, _add_sweep, _add_design, _add_export_estimator, _add_export_ssp, _add_export_system):
        add(commands)
    return parser

def _terminated(signum, frame) -> None:
    raise KeyboardInterrupt


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"cosim: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    import warnings

    warnings.showwarning = _one_line_warning  # e.g. the estimators falling back to numpy, said once
    signal.signal(signal.SIGTERM, _terminated)  # stopped like Ctrl-C: the run keeps what it recorded
    for stream in (sys.stdout, sys.stderr):  # a terminal without UTF-8 gets Δ and σ escaped, not a crash
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    try:
        os.getcwd()
    except FileNotFoundError:  # every relative path would fail, each with a stranger message
        print("cosim: error: the current folder no longer exists; cd into one that does", file=sys.stderr)
        return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "modelica_path", None) is None and args.command == "build-fmu":
        args.modelica_path = ["modelica"]
    stdout, sys.stdout = sys.stdout, _Output(sys.stdout)
    try:
        status = args.handler(args)
        sys.stdout.flush()  # here, where its failure is handled, not at exit
        return status
    except _OutputError as exc:
        stdout = open(os.devnull, "w")  # (else its buffer fails once more at exit)
        print(f"cosim {args.command}: error: its output cannot be written ({exc.strerror or exc})", file=sys.stderr)
        return 2
    except UserError as exc:
        print(f"cosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"cosim {args.command}: interrupted" + (f" {exc}" if str(exc) else ""), file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`)
        stdout = open(os.devnull, "w")
        return 0
    except Exception as exc:
        return _internal_error(args, exc)
    finally:
        sys.stdout = stdout


class _OutputError(OSError):
    """Standard output failed (a full disk, /dev/full): the user's to fix, not a bug of ours."""


class _Output:
    """``sys.stdout`` with its write failures told apart from everything else that can fail."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        return self._guarded(self._stream.write, text)

    def flush(self) -> None:
        self._guarded(self._stream.flush)

    def _guarded(self, call, *args):
        try:
            return call(*args)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise _OutputError(exc.errno, exc.strerror) from None

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _internal_error(args: argparse.Namespace, exc: Exception) -> int:
    """A bug of ours: one line for the user, the traceback on request."""
    if os.environ.get("COSIM_DEBUG"):
        raise exc
    print(f"cosim {args.command}: internal error: {type(exc).__name__}: {exc} "
          "(set COSIM_DEBUG=1 for the traceback)", file=sys.stderr)
    return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
