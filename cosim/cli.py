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
