"""The `cosim` command line.

Every sub-command turns the project's own errors into one line on stderr and
exit status 2; a Python traceback reaching the user is a bug.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

PROJECT_FMU = Path("fmus/TwoMassDrive.fmu")
PROJECT_MODEL = "TwoMassDrive.Drive"


class UserError(Exception):
    """An error caused by the user's input, reported as one line without a traceback."""


def _build_fmu(args: argparse.Namespace) -> int:
    from .fmu_build import BuildOptions, ModelError, build_fmu

    roots = tuple(Path(p) for p in args.modelica_path)
    for root in roots:
        if not root.is_dir():
            raise UserError(
                f"Modelica path '{root}' is not a directory (run from the project root or pass --modelica-path)"
            )
    output = Path(args.output) if args.output else Path("fmus") / f"{args.model.split('.')[0]}.fmu"
    try:
        options = BuildOptions(
            model=args.model,
            roots=roots,
            output=output,
            identifier=args.identifier,
            internal_step=args.internal_step,
        )
        path = build_fmu(options)
    except ModelError as exc:
        raise UserError(exc.one_line()) from None
    print(f"built {path} from {args.model}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from .run import run_scenario
    from .yaml_source import ScenarioError

    try:
        result = run_scenario(args.scenario, args.set or [], out=args.out, figures=False if args.no_figures else None)
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    print(result.table())
    for problem in result.problems:
        print(f"warning: {problem}", file=sys.stderr)
    print(result.summary())
    return 0 if result.complete else 1


def _paper_tests(args: argparse.Namespace) -> int:
    from .paper import run_paper_tests
    from .yaml_source import ScenarioError

    try:
        run_paper_tests(Path(args.scenarios), Path(args.out))
    except ScenarioError as exc:
        raise UserError(str(exc)) from None
    except RuntimeError as exc:
        raise UserError(str(exc)) from None
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulation of two-mass drive FMUs with NEKF/MNEKF estimators.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    build = commands.add_parser(
        "build-fmu",
        help="build an FMI 2.0 Co-Simulation FMU from a Modelica model",
        description=(
            "Flatten a Modelica model with rumoca, generate C with sympy and compile it with "
            "fmpy's build tooling. Without arguments: rebuild fmus/TwoMassDrive.fmu from modelica/."
        ),
    )
    build.add_argument("--model", default=PROJECT_MODEL, help="Modelica class (default %(default)s)")
    build.add_argument(
        "--modelica-path",
        action="append",
        default=None,
        metavar="DIR",
        help="directory holding the top-level package (repeatable; default modelica)",
    )
    build.add_argument("--output", "-o", help="FMU file to write (default fmus/<Package>.fmu)")
    build.add_argument("--identifier", help="FMI model identifier (default: the top-level package name)")
    build.add_argument(
        "--internal-step",
        type=float,
        default=2.5e-4,
        metavar="SECONDS",
        help="step of the FMU's internal RK4 integrator (default %(default)s s)",
    )
    build.set_defaults(handler=_build_fmu)

    run = commands.add_parser(
        "run",
        help="run a scenario file",
        description="Co-simulate a scenario: plant FMU (or recording), signals, noise, estimators; "
        "write timeseries, metrics and figures, print the Table-2-style table.",
    )
    run.add_argument("scenario", help="scenario YAML file")
    run.add_argument("--out", help="results folder (default results/<scenario name>/)")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a scenario key, e.g. --set estimators[0].gamma=2e5 (repeatable)")
    run.add_argument("--no-figures", action="store_true", help="skip the figures")
    run.set_defaults(handler=_run)

    paper = commands.add_parser(
        "paper-tests",
        help="run the paper's tests 1-4 and print Table 4",
        description="Run scenarios/test1.yaml ... test4.yaml, print their tables and Table 4 "
        "(tests 2-4 relative to test 1), draw Figure 4.",
    )
    paper.add_argument("--scenarios", default="scenarios", help="folder with test1.yaml ... test4.yaml")
    paper.add_argument("--out", default="results/paper-tests", help="results folder (default %(default)s)")
    paper.set_defaults(handler=_paper_tests)

    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "modelica_path", None) is None and args.command == "build-fmu":
        args.modelica_path = ["modelica"]
    try:
        return args.handler(args)
    except UserError as exc:
        print(f"cosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cosim {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
