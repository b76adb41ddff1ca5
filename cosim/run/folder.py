"""The results folder of a run: owned while written, replaced whole when done.

A run writes into a private staging folder beside its target (``.NAME.writing-PID``) and
holds a lock file ``NAME.lock`` (its process id) meanwhile: a second run into the same
folder is refused with a clear message while the first is alive (a lock left by a killed
run is taken over, and so are the staging folders of runs that are no longer alive).
When the run is done — complete, or stopped early with everything it recorded written,
``run.json`` says which — the staging folder replaces the target whole, so a results
folder never mixes the files of two runs.

What is never removed:

- a folder that is not a results folder of ours (no ``run.json`` written by cosim), with
  or without ``--force``;
- a file in a results folder that cosim did not write: refused without ``force``; with
  ``force`` it is moved, unchanged, into the new results folder (same path as before);
- the files a run reads (its scenario, FMUs, recordings): a target holding one is refused;
- a complete earlier result, when this run could not write its own (a full disk): the
  earlier result stays as it was and what this run has is put beside it, ``NAME.incomplete``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path
from typing import Iterable


class ResultsFolderError(Exception):
    """The results folder cannot be used; the message says why."""


class FolderBusy(ResultsFolderError):
    """Another live process is writing the results folder: not this run's fault, nor lasting."""


# What the output writer puts into a results folder (cosim.run.outputs); anything else is
# the user's.
OURS = frozenset({"run.json", "metrics.json", "metrics.csv", "scenario.resolved.yaml", "timeseries.csv",
                  "timeseries.mat", "timeseries.parquet", ".timeseries.raw", "figures", "report.html"})
LEFTOVER = re.compile(r"^\.(?P<name>.+)\.(?:writing|previous)-(?P<pid>\d+)$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def status_of(folder: Path) -> dict | None:
    """The ``run.json`` of a results folder cosim wrote, or None if it is not one."""
    try:
        status = json.loads((folder / "run.json").read_text())
    except (OSError, ValueError):
        return None
    return status if isinstance(status, dict) and "scenario" in status and "complete" in status else None


class ResultsFolder:
    def __init__(self, target: Path, force: bool = False, reads: Iterable[Path] = ()):
        self.target = Path(target).absolute()
        if not self.target.name:  # "/": a results folder is replaced whole, and its lock sits beside it
            raise ResultsFolderError(f"--out {target}: expected a folder of its own for the results, not the root of "
                                     "the file system")
        self.force = force
        self.reads = [Path(p).resolve() for p in reads]
        self.lock = self.target.with_name(self.target.name + ".lock")
        self.staging = self.target.with_name(f".{self.target.name}.writing-{os.getpid()}")
        self._locked = False

    def __enter__(self) -> "ResultsFolder":
        try:
            self._check_target()
        except OSError as exc:  # a name too long for the file system, a folder that cannot be read
            raise ResultsFolderError(f"--out {self.target}: cannot be used ({exc.strerror or exc})") from None
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
            self._acquire()
            self._remove_leftovers()
            self.staging.mkdir()
        except OSError as exc:
            self._release()
            raise ResultsFolderError(f"--out {self.target}: cannot be written ({exc.strerror or exc})") from None
        return self

    def _check_target(self) -> None:
        target = self.target
        if target.exists() and not target.is_dir():
            raise ResultsFolderError(f"--out {target}: expected a folder, it is a file")
        if not target.is_dir() or not any(target.iterdir()):
            return
        resolved = target.resolve()
        for path in self.reads:
            if resolved == path or resolved in path.parents:
                raise ResultsFolderError(f"--out {target}: the folder holds {path}, which this run reads; "
                                         "choose another --out (results folders are replaced whole)")
        if status_of(target) is None:
            raise ResultsFolderError(f"--out {target}: the folder holds files but no run.json of cosim, so it is "
                                     "not a results folder of ours and is never replaced (not with --force "
                                     "either); choose another --out")
        foreign = self.foreign()
        if foreign and not self.force:
            raise ResultsFolderError(f"--out {target}: the results folder also holds files cosim did not write "
                                     f"({', '.join(sorted(p.name for p in foreign)[:5])}); pass --force to keep "
                                     "them in the new results folder, or choose another --out")

    def foreign(self) -> list[Path]:
        """The entries of the target that cosim did not write."""
        if not self.target.is_dir():
            return []
        return [p for p in self.target.iterdir() if p.name not in OURS]

    def _remove_leftovers(self) -> None:
        """Staging and replaced folders of runs into this target that were killed (their
        process is gone); called with the lock held, so no live run owns them."""
        for path in self.target.parent.iterdir():
            match = LEFTOVER.match(path.name)
            if match and match["name"] == self.target.name and path.is_dir() and not _alive(int(match["pid"])):
                shutil.rmtree(path, ignore_errors=True)

    def _acquire(self) -> None:
        for _ in range(2):
            try:
                descriptor = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    owner = int(self.lock.read_text().strip() or 0)
                except (OSError, ValueError):
                    owner = 0
                if owner and owner != os.getpid() and _alive(owner):
                    raise FolderBusy(f"--out {self.target}: another cosim run (process {owner}) is writing "
                                             "this folder; wait for it or choose another --out") from None
                self.lock.unlink(missing_ok=True)  # left by a run that was killed
                continue
            with os.fdopen(descriptor, "w") as handle:
                handle.write(str(os.getpid()))
            self._locked = True
            return
        raise ResultsFolderError(f"--out {self.target}: its lock {self.lock} cannot be taken")

    def publish(self) -> Path:
        """Put the staging folder in the target's place (the previous result set goes; the
        user's files in it are moved into the new one first)."""
        for path in self.foreign():
            path.rename(self.staging / path.name)
        previous = self.target.with_name(f".{self.target.name}.previous-{os.getpid()}")
        if self.target.exists():
            self.target.rename(previous)
        self.staging.rename(self.target)
        shutil.rmtree(previous, ignore_errors=True)
        return self.target

    def publish_incomplete(self) -> Path:
        """A run whose outputs could not all be written: it replaces the target unless the
        target holds a complete result, which stays; then it goes to ``NAME.incomplete``."""
        earlier = status_of(self.target) if self.target.is_dir() else None
        if not (earlier and earlier.get("complete")):
            return self.publish()
        aside = self.target.with_name(self.target.name + ".incomplete")
        if aside.exists() and (not aside.is_dir() or {p.name for p in aside.iterdir()} - OURS):
            aside = self.target.with_name(f"{self.target.name}.incomplete-{os.getpid()}")  # that one is not ours
        shutil.rmtree(aside, ignore_errors=True)  # an earlier incomplete result of ours
        self.staging.rename(aside)
        return aside

    def _release(self) -> None:
        if self._locked:
            self.lock.unlink(missing_ok=True)
            self._locked = False

    def __exit__(self, *exc) -> None:
        if self.staging.exists():  # not published: an error before the outputs were written
            shutil.rmtree(self.staging, ignore_errors=True)
        self._release()
