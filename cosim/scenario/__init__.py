"""Scenario files: the schema, the YAML source with its lines, validation and checks.

``load_scenario(path)`` returns the validated :class:`Scenario` and its
:class:`Document` (the data with the line of every key), which later stages use to
point their own errors at the file.
"""

from .load import load_scenario, validate
from .schema import DEFAULT_T2N, Scenario, resolve_time_constant
from .source import Document, ScenarioError, apply_override, load_document, parse_key, set_value

__all__ = [
    "DEFAULT_T2N",
    "Document",
    "Scenario",
    "ScenarioError",
    "apply_override",
    "load_document",
    "load_scenario",
    "parse_key",
    "resolve_time_constant",
    "set_value",
    "validate",
]
