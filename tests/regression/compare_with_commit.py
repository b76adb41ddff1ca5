"""Bit-for-bit comparison of the shipped studies between this tree and another commit.

    python tests/regression/compare_with_commit.py [REV]      (default REV: HEAD)

Checks REV out into a temporary git worktree, runs the same commands there (with that
tree's code) and here, and compares the result files byte for byte:
``timeseries.csv`` and ``metrics.json`` of test1-4, the adaptive drive and the vendor's SI
plant, and ``sweep.csv`` of the extended study. A refactoring that claims "behaviour unchanged" must pass this
against the commit before it. Prints one line per file and exits 1 on any difference.
"""

from __future__ import annotations

import argparse
import filecmp
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("test1", "test2", "test3", "test4", "adaptive", "vendor_si")


def produce(tree: Path, out: Path) -> None:
    """Run the scenarios and the extended sweep with the code of ``tree``.

    A tree with the native estimator kernel gets it built in place first, so that both
    sides use the same backend (the installed one would belong to the other tree).
    """
    env = dict(os.environ, PYTHONPATH=str(tree))
    builder = tree / "estimators" / "native" / "build.py"
    if builder.exists() and not list(builder.parent.glob("_kernel*.so")):
        subprocess.run([sys.executable, str(builder)], check=True, env=env, cwd=tree, capture_output=True)
    for name in SCENARIOS:
        subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(tree / "scenarios" / f"{name}.yaml"),
                        "--out", str(out / name), "--no-figures"], check=True, env=env, cwd=tree,
                       stdout=subprocess.DEVNULL)
    subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", str(tree / "scenarios" / "extended.yaml"),
                    "--out", str(out / "extended"), "--workers", "0"], check=True, env=env, cwd=tree,
                   stdout=subprocess.DEVNULL)


def compare(a: Path, b: Path) -> list[str]:
    files = [Path(n) / f for n in SCENARIOS for f in ("timeseries.csv", "metrics.json")]
    files.append(Path("extended") / "sweep.csv")
    differing = []
    for relative in files:
        same = (a / relative).exists() and (b / relative).exists() and filecmp.cmp(a / relative, b / relative, shallow=False)
        print(f"{'same' if same else 'DIFFERENT':>9}  {relative}")
        if not same:
            differing.append(str(relative))
    return differing


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", nargs="?", default="HEAD")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        worktree = scratch / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(worktree), args.rev],
                       check=True, capture_output=True)
        try:
            produce(worktree, scratch / "before")
            produce(ROOT, scratch / "after")
            differing = compare(scratch / "before", scratch / "after")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(worktree)], capture_output=True)
    print("bit-identical" if not differing else f"{len(differing)} file(s) differ")
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
