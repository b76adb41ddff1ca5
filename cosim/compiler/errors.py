"""The exporter's error: one line that names the construct and where it was written."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SourceLocation:
    """A line of a Modelica file, as far as it could be recovered."""

    file: Path | None
    line: int | None
    snippet: str

    def __str__(self) -> str:
        if self.file is None:
            return "<unknown location>"
        return f"{self.file}:{self.line}"


class ModelError(Exception):
    """A model the exporter cannot turn into an FMU, with the offending source line."""

    def __init__(self, message: str, location: SourceLocation | None = None):
        self.message = message
        self.location = location
        super().__init__(self.one_line())

    def one_line(self) -> str:
        if self.location is None or self.location.file is None:
            return self.message
        snippet = f"  [{self.location.snippet}]" if self.location.snippet else ""
        return f"{self.location}: {self.message}{snippet}"
