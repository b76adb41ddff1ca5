"""An FMU file before it runs: its model description, its binary, its interfaces, and the
error every FMU call raises (:class:`PlantError`, quoting the FMU's own messages)."""

from __future__ import annotations

from pathlib import Path


class PlantError(Exception):
    """The plant failed or refused a call; ``log`` holds the FMU's last messages."""

    def __init__(self, message: str, log: list[str] | None = None):
        self.log = list(log or [])
        text = message
        if self.log:  # one line: an FMU's message may span several (a Python traceback)
            text += "; FMU log: " + " | ".join(" ".join(m.split()) for m in self.log[-5:])
        super().__init__(text)


class InterfaceError(PlantError):
    """The FMU has not the interface asked for (``interface:``)."""


_PROBED: dict[tuple, str | None] = {}


def probe_binary(path: Path, directory: Path, description, identifier: str) -> None:
    """Load the FMU's binary in a child process first: a broken one (truncated, built for
    another system) can crash the loading process with SIGBUS, so ours must not be the
    first to try. Once per FMU file (name, size, time) and process."""
    import subprocess
    import sys

    import fmpy

    folder = fmpy.platform_tuple if description.fmiVersion.startswith("3") else fmpy.platform
    binary = directory / "binaries" / folder / (identifier + fmpy.sharedLibraryExtension)
    if not binary.exists():
        raise PlantError(f"{path.name}: no binary for this platform (expected binaries/{folder}/{binary.name})")
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key not in _PROBED:
        completed = subprocess.run([sys.executable, "-S", "-c", "import ctypes, sys; ctypes.CDLL(sys.argv[1])",
                                    str(binary)], capture_output=True, text=True, timeout=60)
        if completed.returncode == 0:
            _PROBED[key] = None
        else:
            lines = completed.stderr.strip().splitlines()
            why = (f"the loader crashed with signal {-completed.returncode}" if completed.returncode < 0
                   else lines[-1] if lines else f"exit status {completed.returncode}")
            # the FMU's own path of the binary, not the temporary folder it was unpacked into
            why = why.replace(str(binary), f"binaries/{folder}/{binary.name}")
            _PROBED[key] = f"{path.name}: its binary {binary.name} cannot be loaded ({why})"
    if _PROBED[key]:
        raise PlantError(_PROBED[key])


_DESCRIPTIONS: dict[tuple, object] = {}


def read_description(path: Path):
    """fmpy's model description of the FMU file, parsed once per file (name, size, time) and
    process: a sweep opens the same FMU for every trajectory. Treat it as read-only."""
    from fmpy import read_model_description

    try:
        stat = Path(path).stat()
        key = (str(Path(path).resolve()), stat.st_size, stat.st_mtime_ns)
        if key not in _DESCRIPTIONS:
            if len(_DESCRIPTIONS) > 64:  # a process that reads many FMUs keeps the recent ones
                _DESCRIPTIONS.clear()
            _DESCRIPTIONS[key] = read_model_description(str(path))
        return _DESCRIPTIONS[key]
    except Exception as exc:  # fmpy raises plain exceptions for broken archives
        raise PlantError(f"{path}: not a readable FMU ({exc})") from None


def chosen_interface(description, interface: str) -> str:
    """``interface`` with ``auto`` made Co-Simulation where the FMU has it, else Model Exchange."""
    if interface != "auto":
        return interface
    return "co-simulation" if description.coSimulation is not None else "model-exchange"


def interface_problem(description, interface: str, file_name: str) -> str | None:
    """Why the FMU cannot be opened through ``interface`` (None when it can); the one sentence
    of both ``cosim check`` and ``cosim run``."""
    has = {"co-simulation": description.coSimulation is not None, "model-exchange": description.modelExchange is not None}
    wanted = chosen_interface(description, interface)
    if has[wanted]:
        return None
    others = [name for name, present in has.items() if present]
    return (f"{file_name} has no {wanted} interface; it has {', '.join(others) or 'none'}"
            + (" (interface: auto takes what there is)" if others else ""))
