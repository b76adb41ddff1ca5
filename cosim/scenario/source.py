"""YAML documents that remember the line of every key, and `--set KEY=VALUE` overrides.

Scenario errors must name the file, the key path and the line; PyYAML's composed node
tree carries the marks, so the document is built from the nodes here, recording the
line of each key path on the way.
"""

from __future__ import annotations

import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

import yaml



class ScenarioError(Exception):
    """A scenario that cannot be run: which file, which key, which line, what was expected."""

    def __init__(self, file: str | Path | None, key: str | None, line: int | None, message: str):
        self.file = str(file) if file is not None else None
        self.key = key
        self.line = line
        self.message = message
        where = self.file or "<scenario>"
        if line is not None:
            where += f":{line}"
        super().__init__(f"{where}: {key + ': ' if key else ''}{message}")


EVERY = "*"  # a key part ``[*]``: every item of the list there


def format_path(path) -> str:
    text = ""
    for part in path:
        if isinstance(part, int) or part == EVERY:
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text


@dataclass
class Document:
    """A parsed YAML mapping with the line of each key path (1-based)."""

    data: dict
    file: str
    lines: dict = field(default_factory=dict)
    overridden: set = field(default_factory=set)
    override_origin: str = "--set"

    def line_of(self, path) -> int | None:
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return None

    def error(self, path, message: str) -> ScenarioError:
        path = tuple(path)
        if path and any(path[: i + 1] in self.overridden for i in range(len(path))):
            return ScenarioError(self.file, format_path(path), None, f"{message} (set by {self.override_origin})")
        return ScenarioError(self.file, format_path(path) or None, self.line_of(path), message)


MAX_VALUES = 200_000  # a scenario is far smaller; YAML aliases could make it explode


class _Builder(yaml.constructor.SafeConstructor):
    def __init__(self, file: str):
        super().__init__()
        self.file = file
        self.lines: dict = {}
        self.values = 0
        self.active: set[int] = set()  # the nodes being built: an alias to one of them is a cycle

    def build(self, node, path=()):
        self.values += 1
        if self.values > MAX_VALUES:
            raise ScenarioError(self.file, format_path(path) or None, node.start_mark.line + 1,
                                f"holds more than {MAX_VALUES:,} values, where a scenario has hundreds: a long "
                                "table belongs in a CSV file that a signal or a recording names (or YAML aliases "
                                "repeat one item many times)")
        if id(node) in self.active:
            raise ScenarioError(self.file, format_path(path) or None, node.start_mark.line + 1,
                                "a YAML alias refers to the item that contains it")
        if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
            self.active.add(id(node))
            try:
                return self._build(node, path)
            finally:
                self.active.discard(id(node))
        return self.construct_object(node, deep=True)

    def _build(self, node, path):
        if isinstance(node, yaml.MappingNode):
            result = {}
            for key_node, value_node in node.value:
                key = self.construct_object(key_node, deep=True)
                if not isinstance(key, (str, int, float, bool)) or isinstance(key, bool):
                    raise ScenarioError(self.file, format_path(path) or None, key_node.start_mark.line + 1,
                                        f"keys must be names, got {key!r}")
                key = str(key)
                if key in result:
                    raise ScenarioError(self.file, format_path(path + (key,)), key_node.start_mark.line + 1,
                                        "duplicate key")
                self.lines[path + (key,)] = key_node.start_mark.line + 1
                result[key] = self.build(value_node, path + (key,))
            return result
        if isinstance(node, yaml.SequenceNode):
            items = []
            for i, item in enumerate(node.value):
                self.lines[path + (i,)] = item.start_mark.line + 1
                items.append(self.build(item, path + (i,)))
            return items
        return self.construct_object(node, deep=True)


# libyaml's parser where PyYAML was built with it (its wheels are): the same nodes, marks and
# resolver as the pure-Python one, five times faster on a long file.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
TOO_DEEP = "not valid YAML for a scenario: nested too deeply"


def parse_yaml(text: str, file: str) -> Document:
    try:
        node = yaml.compose(text, Loader=_LOADER)
    except RecursionError:  # the pure-Python parser, at Python's recursion limit
        raise ScenarioError(file, None, None, TOO_DEEP) from None
    except yaml.YAMLError as exc:
        if "maximum nesting depth" in str(getattr(exc, "problem", "")):  # libyaml's limit, 1000 levels
            raise ScenarioError(file, None, None, TOO_DEEP) from None
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(file, None, mark.line + 1 if mark else None, f"not valid YAML: {problem}") from None
    if node is None:
        raise ScenarioError(file, None, None, "the file is empty; expected a mapping of scenario keys")
    builder = _Builder(file)
    try:
        data = builder.build(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise ScenarioError(file, None, mark.line + 1 if mark else None, f"not valid YAML: {exc}") from None
    except RecursionError:
        raise ScenarioError(file, None, None, TOO_DEEP) from None
    except (ValueError, TypeError, OverflowError) as exc:
        raise ScenarioError(file, None, None, f"not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ScenarioError(file, None, node.start_mark.line + 1,
                            f"expected a mapping of scenario keys, got {type(data).__name__}")
    return Document(data=data, file=file, lines=builder.lines)


# The largest scenario or study file read: parsing and locating every key costs about 1.3 s a MiB,
# and a longer table belongs in the CSV or MAT file a signal or a recording names.
MAX_DOCUMENT_BYTES = 1 << 20


def load_document(path: Path) -> Document:
    """The YAML file at ``path`` with the line of every key; a path that is no regular file of
    at most ``MAX_DOCUMENT_BYTES`` is a one-line error before anything is read."""
    if str(path) == "-":
        raise ScenarioError(path, None, None, "a scenario is read from its file, not from standard input; give "
                                              "the file's name")
    try:
        info = Path(path).stat()
    except FileNotFoundError:
        raise ScenarioError(path, None, None, "no such file") from None
    except OSError as exc:  # a symbolic link that loops, a name too long
        raise ScenarioError(path, None, None, f"cannot be read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(info.st_mode):
        raise ScenarioError(path, None, None, "expected a scenario file, this is a folder")
    if not stat.S_ISREG(info.st_mode):
        raise ScenarioError(path, None, None, "expected a scenario file, this is a device, pipe or socket")
    if info.st_size > MAX_DOCUMENT_BYTES:
        raise ScenarioError(path, None, None, f"expected a YAML file of at most {MAX_DOCUMENT_BYTES >> 20} MiB, "
                                              f"it has {info.st_size / 2**20:.1f} MiB; put long tables in a CSV file "
                                              "that a signal or a recording names")
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(path, None, None, f"cannot be read: {exc}") from None
    return parse_yaml(text, str(path))


_PART = re.compile(r"([^.\[\]]+)|\[(\d+|\*)\]")


def parse_key(key: str) -> tuple:
    """``estimators[0].gamma`` or ``estimators.0.gamma`` -> ``("estimators", 0, "gamma")``;
    ``estimators[*].filter.R`` -> ``("estimators", EVERY, "filter", "R")`` (every estimator)."""
    if not key or key.startswith(".") or key.endswith("."):
        raise ValueError(f"'{key}' is not a key path")
    parts = []
    position = 0
    for match in _PART.finditer(key):
        if match.start() != position and key[position:match.start()] != ".":
            raise ValueError(f"'{key}' is not a key path")
        name, index = match.groups()
        if index == EVERY:
            parts.append(EVERY)
        else:
            parts.append(int(index) if index is not None else (int(name) if name.isdigit() else name))
        position = match.end()
    if position != len(key):
        raise ValueError(f"'{key}' is not a key path")
    return tuple(parts)


def apply_override(document: Document, assignment: str) -> None:
    """Apply one ``KEY=VALUE`` (VALUE read as YAML) to the document."""
    if "=" not in assignment:
        raise ScenarioError(document.file, assignment, None, "--set expects KEY=VALUE")
    key, _, raw = assignment.partition("=")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        value = raw
    set_value(document, key.strip(), value)


def set_value(document: Document, key: str, value) -> None:
    """Set the value at a key path (``estimators[0].gamma``), creating mappings on the way;
    a ``[*]`` sets it in every item of the list there (``estimators[*].filter.R``)."""
    try:
        path = parse_key(key)
    except ValueError as exc:
        raise ScenarioError(document.file, key, None, f"--set: {exc}") from None
    for concrete in _expand_every(document, path):
        _set_path(document, concrete, value)


def _expand_every(document: Document, path: tuple) -> list[tuple]:
    """The concrete paths of ``path``, each ``[*]`` replaced by every index of its list."""
    if EVERY not in path:
        return [path]
    at = path.index(EVERY)
    target = document.data
    for part in path[:at]:
        try:
            target = target[part]
        except (KeyError, IndexError, TypeError):
            target = None
            break
    if not isinstance(target, list) or not target:
        raise ScenarioError(document.file, format_path(path[:at]), document.line_of(path[:at]),
                            "--set: [*] needs a non-empty list here")
    return [p for i in range(len(target)) for p in _expand_every(document, (*path[:at], i, *path[at + 1:]))]


def _set_path(document: Document, path: tuple, value) -> None:
    target = document.data
    for depth, part in enumerate(path[:-1]):
        nxt = path[depth + 1]
        if isinstance(target, dict) and isinstance(part, str):
            if part not in target or not isinstance(target[part], (dict, list)):
                target[part] = [] if isinstance(nxt, int) else {}
            target = target[part]
        elif isinstance(target, list) and isinstance(part, int):
            if not 0 <= part < len(target):
                raise ScenarioError(document.file, format_path(path[: depth + 1]), None,
                                    f"--set: index {part} is out of range (the list has {len(target)} items)")
            target = target[part]
        else:
            raise ScenarioError(document.file, format_path(path[: depth + 1]), None, "--set: not a mapping or list here")
    last = path[-1]
    if isinstance(target, dict) and isinstance(last, str):
        target[last] = value
    elif isinstance(target, list) and isinstance(last, int) and 0 <= last < len(target):
        target[last] = value
    else:
        raise ScenarioError(document.file, format_path(path), None, "--set: cannot assign here")
    document.overridden.add(path)
