"""Where in the YAML a pydantic error is, and what to tell the user about it.

pydantic reports a location such as ``("estimators", 0, "MNEKF", "filter", "R")``: the
names of union members (``MNEKF``, ``fmu``, ``OpeningSpec`` ...) are part of it but are no
keys of the document. They are read off the schema itself (every ``type: Literal[...]``
field, every plant ``kind`` and every model's name), so adding a signal or an estimator type needs no list
kept by hand here.
"""

from __future__ import annotations

import difflib
import typing

from pydantic import BaseModel

from .source import Document

_ALIASES = {"source": "from", "target": "to"}


def _schema_models() -> list[type[BaseModel]]:
    """Every pydantic model of the project's file formats (scenario and study files)."""
    found, pending = [], list(BaseModel.__subclasses__())
    while pending:
        model = pending.pop()
        pending.extend(model.__subclasses__())
        if model.__module__.startswith("cosim."):
            found.append(model)
    return found


def union_tags() -> set[str]:
    """The tags of the schema's unions: ``type`` literals, plant kinds, and the names of the
    models a plain union tries (a setting that is a word or a mapping, ``filter.walk``)."""
    tags = set()
    for model in _schema_models():
        tags.add(model.__name__)
        field = model.model_fields.get("type")
        if field is not None and typing.get_origin(field.annotation) is typing.Literal:
            tags.update(typing.get_args(field.annotation))
        kind = getattr(model, "kind", None)
        if isinstance(kind, str):
            tags.add(kind)
    return tags


def known_keys() -> set[str]:
    """Every key a scenario or study file may use (for "did you mean" hints)."""
    keys = set()
    for model in _schema_models():
        for name, info in model.model_fields.items():
            keys.add(info.alias or name)
    return keys


def locate(document: Document, error: dict) -> tuple:
    """Map a pydantic error location onto the document's key path."""
    tags = union_tags()
    path = []
    data = document.data
    loc = error["loc"]
    for position, part in enumerate(loc):
        if isinstance(part, int):
            path.append(part)
            data = data[part] if isinstance(data, list) and 0 <= part < len(data) else None
        elif isinstance(data, dict):
            # a field reported by its name whose key in the file is its alias (``from`` of a connection)
            key = _ALIASES[part] if part not in data and _ALIASES.get(part) in data else part
            deeper = position + 1 < len(loc)
            if part in tags and deeper and not isinstance(data.get(part), (dict, list)):
                continue  # a union member's name (e.g. the plant kind "fmu"), not a key
            if key in data or (part.isidentifier() and part not in tags):
                path.append(key)
                data = data.get(key)
    return tuple(path)


def message(error: dict) -> str:
    """One line for one pydantic error, with the nearest known key for an unknown one."""
    text = error["msg"]
    if text.startswith("Value error, "):
        text = text[len("Value error, "):]
    if error["type"] == "extra_forbidden":
        key = str(error["loc"][-1]) if error["loc"] else ""
        if key in known_keys():  # a real key, of another kind of item (a recording key in an FMU plant, say)
            return "not a key of this kind of item"
        close = difflib.get_close_matches(key, sorted(known_keys()), n=1, cutoff=0.75)
        return f"unknown key (did you mean {close[0]!r}?)" if close else "unknown key"
    if error["type"] == "missing":
        return "required key is missing"
    if error["type"] == "union_tag_invalid":
        context = error.get("ctx", {})
        return f"expected one of {context.get('expected_tags')}, got {context.get('tag')!r}"
    given = error.get("input")
    if not isinstance(given, (dict, list)) and "got " not in text:
        return f"{text} (got {given!r})"
    return text


def most_useful(errors: list[dict]) -> dict:
    """The error to report of several: a misspelt key first (it shows as an unknown key
    and a missing one, and the unknown key has a line), else the most specific (a
    discriminated union reports one error per member)."""
    for kind in ("extra_forbidden", "missing"):
        for error in errors:
            if error["type"] == kind:
                return error
    return max(errors, key=lambda e: len(e["loc"]))


def scenario_error(document: Document, errors: list[dict]):
    """The :class:`ScenarioError` for a failed validation of ``document``."""
    first = most_useful(errors)
    path = locate(document, first)
    if first["type"] in ("union_tag_invalid", "union_tag_not_found"):
        path = path + ("type",)
    return document.error(path, message(first))
