"""MkDocs hook: the reference pages generated at build time, so that they cannot go stale.

- ``reference/scenario-keys.md``: every key of a scenario file, from the pydantic schema
  (``cosim/scenario/schema.py``, each field's attribute docstring is its description);
- ``reference/cli.md``: every ``cosim`` command's help, from the argparse parser;
- on ``estimators.md``, the marker ``<!-- constants -->``: every module's table of constants with
  their provenance (``estimators.provenance``), from the modules that run them.
"""

from __future__ import annotations

import inspect
import os
import re
import sys
import typing
from pathlib import Path

from mkdocs.structure.files import File

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


CONSTANT_MODULES = {
    "estimators.config": "The filters' defaults (`FilterConfig`)",
    "estimators.mnekf": "The MNEKF's second layer (`SecondLayer`)",
    "estimators.changes": "The change test (`ChangeDetection`)",
    "estimators.load_steps": "The load-step test (`LoadSteps`)",
    "estimators.opening": "The opened walk of the parameters (`WalkOpening`)",
    "estimators.consistency": "The innovation test",
    "estimators.side_by_side": "Estimators side by side: the input search, the shaft check",
    "estimators.shaft_check": "The shaft check (`ShaftCheck`)",
    "cosim.run.trust": "The end-of-run trust checks",
}


def constants_tables() -> str:
    import importlib

    from estimators.provenance import markdown

    parts = []
    for module, title in CONSTANT_MODULES.items():
        parts += [f"### {title}", "", f"`{module}.CONSTANTS`:", "", markdown(importlib.import_module(module).CONSTANTS),
                  ""]
    return "\n".join(parts)


def on_page_markdown(markdown, page, config, files):
    if page.file.src_path == "estimators.md":
        return markdown.replace("<!-- constants -->", constants_tables())
    return markdown


# A Sphinx role in a docstring (:class:`~estimators.changes.ChangeDetection`), which the
# docstrings keep for IDEs and help(): on the site the name as code, the last part with ~.
_ROLE = re.compile(r":(?:class|func|meth|attr|mod|data|exc|obj):<code>(~?)([\w.]+)</code>")


def on_page_content(html, page, config, files):
    return _ROLE.sub(lambda m: f"<code>{m[2].rsplit('.', 1)[-1] if m[1] else m[2]}</code>", html)


def on_files(files, config):
    files.append(File.generated(config, "reference/scenario-keys.md", content=scenario_keys()))
    files.append(File.generated(config, "reference/cli.md", content=cli_reference()))
    return files


def _models(annotation) -> list:
    from pydantic import BaseModel

    if inspect.isclass(annotation) and issubclass(annotation, BaseModel):
        return [annotation]
    found = []
    for argument in typing.get_args(annotation):
        found += _models(argument)
    return found


def _type_text(annotation) -> str:
    from pydantic import BaseModel

    origin, arguments = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        return _type_text(arguments[0])
    if inspect.isclass(annotation) and issubclass(annotation, BaseModel):
        return annotation.__name__.lstrip("_")
    if origin is typing.Literal:
        return " \\| ".join(f"`{a}`" for a in arguments)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        return " \\| ".join(_type_text(a) for a in arguments if a is not type(None)) + (
            " \\| null" if type(None) in arguments else "")
    if origin in (list, tuple, dict):
        inner = ", ".join(_type_text(a) for a in arguments if a is not Ellipsis)
        return f"{origin.__name__}[{inner}]"
    return getattr(annotation, "__name__", str(annotation)).replace("typing.", "")


def _default(field) -> str:
    from pydantic_core import PydanticUndefined

    if field.is_required():
        return "required"
    value = field.default_factory() if field.default is PydanticUndefined and field.default_factory else field.default
    if hasattr(value, "model_dump"):
        return "(defaults below)"
    text = repr(value) if not isinstance(value, str) else value
    return f"`{text}`" if len(text) < 60 else "(see the description)"


def scenario_keys() -> str:
    from cosim.scenario.schema import Scenario, key_descriptions

    lines = ["# Scenario keys", "",
             "Generated from the schema (`cosim/scenario/schema.py`) at every build of this site; each",
             "section is one kind of item and where it appears. Time constants may be written in",
             "seconds or as `x T2N`; paths are relative to the scenario file.", ""]
    queue, seen = [(Scenario, "the scenario file")], set()
    while queue:
        model, where = queue.pop(0)
        if model in seen:
            continue
        seen.add(model)
        title = model.__name__.lstrip("_")
        lines += [f"## {title}", "", f"At: {where}.", "",
                  "| key | type | default | description |", "|---|---|---|---|"]
        descriptions = key_descriptions(model)
        for name, field in model.model_fields.items():
            key = field.alias or name
            description = (descriptions.get(name) or field.description or "").replace("|", "\\|").replace("\n", " ")
            lines.append(f"| `{key}` | {_type_text(field.annotation)} | {_default(field)} | {description} |")
            for inner in _models(field.annotation):
                queue.append((inner, f"`{key}` of {title}"))
        lines.append("")
    return "\n".join(lines)


def cli_reference() -> str:
    os.environ["COLUMNS"] = "100"  # the same wrapping on every machine
    from cosim.cli import build_parser

    parser = build_parser()
    lines = ["# Command line", "", "Generated from the argparse parser (`cosim/cli.py`) at every build of this site.", "",
             "```text", parser.format_help().rstrip(), "```", ""]
    commands = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, sub in commands.choices.items():
        lines += [f"## cosim {name}", "", "```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(lines)
