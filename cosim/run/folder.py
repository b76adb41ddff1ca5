"""The results folder of a run: owned while written, replaced whole when done.

A run writes into a private staging folder beside its target (``.NAME.writing-PID``) and
holds a lock file ``NAME.lock`` (its process id) meanwhile: a second run into the same
folder is refused with a clear message while the first is alive (a lock left by a killed
run is taken over). When the run is done — complete, stopped early or failed while
writing, ``run.json`` says which — the staging folder replaces the target whole, so a
results folder never mixes the files of two runs. A target that exists but is not a
results folder (no ``run.json``) is left alone unless ``force`` is given.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path


class ResultsFolderError(Exception):
    """The results folder cannot be used; the message says why."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class ResultsFolder:
    def __init__(self, target: Path, force: bool = False):
        self.target = Path(target).absolute()
        self.force = force
        self.lock = self.target.with_name(self.target.name + ".lock")
        self.staging = self.target.with_name(f".{self.target.name}.writing-{os.getpid()}")
        self._locked = False

    def __enter__(self) -> "ResultsFolder":
        if self.target.exists() and not self.target.is_dir():
            raise ResultsFolderError(f"--out {self.target}: expected a folder, it is a file")
        if self.target.is_dir() and any(self.target.iterdir()) and not (self.target / "run.json").exists() \
                and not self.force:
            raise ResultsFolderError(f"--out {self.target}: the folder holds files but no run.json, so it is not a "
                                     "results folder of ours; choose another or pass --force to replace it")
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
            self._acquire()
            self.staging.mkdir()
        except OSError as exc:
            self._release()
            raise ResultsFolderError(f"--out {self.target}: cannot be written ({exc.strerror or exc})") from None
        return self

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
                    raise ResultsFolderError(f"--out {self.target}: another cosim run (process {owner}) is writing "
                                             "this folder; wait for it or choose another --out") from None
                self.lock.unlink(missing_ok=True)  # left by a run that was killed
                continue
            with os.fdopen(descriptor, "w") as handle:
                handle.write(str(os.getpid()))
            self._locked = True
            return
        raise ResultsFolderError(f"--out {self.target}: its lock {self.lock} cannot be taken")

    def publish(self) -> Path:
        """Put the staging folder in the target's place (the previous result set goes)."""
        previous = self.target.with_name(f".{self.target.name}.previous-{os.getpid()}")
        if self.target.exists():
            self.target.rename(previous)
        self.staging.rename(self.target)
        shutil.rmtree(previous, ignore_errors=True)
        return self.target

    def _release(self) -> None:
        if self._locked:
            self.lock.unlink(missing_ok=True)
            self._locked = False

    def __exit__(self, *exc) -> None:
        if self.staging.exists():  # not published: an error before the outputs were written
            shutil.rmtree(self.staging, ignore_errors=True)
        self._release()
