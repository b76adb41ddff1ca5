"""Whether a file the user named as an output was written by cosim.

A command that writes an FMU or an SSP archive to a path the user names replaces what is
there only if cosim wrote it: every FMU and SSP the project writes names ``mnekf-cosim`` in
its description (``generationTool`` of an FMU's ``modelDescription.xml`` or of an SSP's
``SystemStructure.ssd``, or the description of a pythonfmu FMU).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

MARK = b"mnekf-cosim"
DESCRIPTIONS = ("modelDescription.xml", "SystemStructure.ssd")


def written_by_cosim(path: Path) -> bool:
    """True if ``path`` is an FMU or SSP archive whose description names cosim as its author."""
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            return any(name in names and MARK in archive.read(name) for name in DESCRIPTIONS)
    except (OSError, zipfile.BadZipFile):
        return False


def foreign_file(path: Path) -> bool:
    """True if writing ``path`` would replace a file that cosim did not write."""
    return path.exists() and not path.is_dir() and not written_by_cosim(path)
