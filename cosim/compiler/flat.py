"""Read a Modelica model through rumoca and turn its flat form into sympy.

rumoca (pinned, see ``pyproject.toml``) parses, checks and flattens the model;
``Model.to_dict("flat")`` gives every scalar variable with its attributes and
every equation as a residual expression tree. This module converts that tree
into sympy expressions and keeps, for each equation and variable, the Modelica
source line it came from, so that later stages can reject what they do not
support with a message that points into the user's file.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import sympy as sp

from .errors import ModelError, SourceLocation

TIME = sp.Symbol("time", real=True)

_BINARY = {
    "Add": lambda a, b: a + b,
    "Sub": lambda a, b: a - b,
    "Mul": lambda a, b: a * b,
    "Div": lambda a, b: a / b,
    "Exp": lambda a, b: a**b,
    "AddElem": lambda a, b: a + b,
    "SubElem": lambda a, b: a - b,
    "MulElem": lambda a, b: a * b,
    "DivElem": lambda a, b: a / b,
    "ExpElem": lambda a, b: a**b,
    "Lt": sp.StrictLessThan,
    "Le": sp.LessThan,
    "Gt": sp.StrictGreaterThan,
    "Ge": sp.GreaterThan,
    "Eq": sp.Eq,
    "Neq": sp.Ne,
    "And": sp.And,
    "Or": sp.Or,
}

_UNARY = {
    "Minus": lambda a: -a,
    "Plus": lambda a: a,
    "ElemMinus": lambda a: -a,
    "ElemPlus": lambda a: a,
    "Not": sp.Not,
}

# Built-in functions that are continuous (or whose discontinuity a fixed-step
# integrator may step across without event handling, as documented).
_FUNCTIONS = {
    "Min": lambda *a: sp.Min(*a),
    "Max": lambda *a: sp.Max(*a),
    "Abs": sp.Abs,
    "Sign": sp.sign,
    "Sqrt": sp.sqrt,
    "Exp": sp.exp,
    "Log": sp.log,
    "Log10": lambda a: sp.log(a, 10),
    "Sin": sp.sin,
    "Cos": sp.cos,
    "Tan": sp.tan,
    "Asin": sp.asin,
    "Acos": sp.acos,
    "Atan": sp.atan,
    "Atan2": sp.atan2,
    "Sinh": sp.sinh,
    "Cosh": sp.cosh,
    "Tanh": sp.tanh,
    "NoEvent": lambda a: a,
}


@dataclass
class FlatVariable:
    """One scalar variable of the flat model with the attributes the FMU needs."""

    name: str
    kind: str  # "parameter", "constant", "input", "output", "local"
    unit: str | None
    description: str
    start: float | None
    fixed: bool | None
    min: float | None
    max: float | None
    binding: sp.Expr | None
    location: SourceLocation
    protected: bool = False

    @property
    def symbol(self) -> sp.Symbol:
        return symbol_of(self.name)


@dataclass
class FlatEquation:
    """A residual equation ``residual = 0`` and where it was written."""

    residual: sp.Expr
    location: SourceLocation
    text: str


@dataclass
class FlatModel:
    """The flattened model: variables by name, equations, derivative symbols."""

    name: str
    variables: dict[str, FlatVariable]
    equations: list[FlatEquation]
    derivatives: dict[str, sp.Symbol] = field(default_factory=dict)
    experiment: dict[str, float] = field(default_factory=dict)
    description: str = ""

    def der(self, name: str) -> sp.Symbol:
        if name not in self.derivatives:
            self.derivatives[name] = sp.Symbol(f"der({name})", real=True)
        return self.derivatives[name]


def symbol_of(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


class _SourceMap:
    """Maps rumoca's source ids to the .mo files under the roots.

    rumoca identifies files by an opaque hash in each span. The file a hash
    stands for is recovered by checking, for every candidate file, that the
    identifiers of the spans carrying that hash are found at those offsets.
    """

    def __init__(self, roots: list[Path]):
        self.files: dict[Path, str] = {}
        for root in roots:
            for path in sorted(Path(root).rglob("*.mo")):
                self.files[path] = path.read_text(encoding="utf-8")
        self._evidence: dict[int, list[tuple[int, int, str]]] = {}
        self._resolved: dict[int, Path | None] = {}

    def add_evidence(self, tree) -> None:
        if isinstance(tree, dict):
            ref = tree.get("VarRef")
            if isinstance(ref, dict) and "span" in ref:
                ident = ref["name"]["name"].rsplit(".", 1)[-1]
                span = ref["span"]
                self._evidence.setdefault(span["source"], []).append(
                    (span["start"], span["end"], ident)
                )
            for value in tree.values():
                self.add_evidence(value)
        elif isinstance(tree, list):
            for value in tree:
                self.add_evidence(value)

    def file_of(self, source: int) -> Path | None:
        if source not in self._resolved:
            best, best_score = None, 0
            evidence = self._evidence.get(source, [])
            for path, text in self.files.items():
                score = sum(1 for s, e, ident in evidence if text[s:e].endswith(ident))
                if score > best_score:
                    best, best_score = path, score
            self._resolved[source] = best
        return self._resolved[source]

    def locate(self, span: dict | None) -> SourceLocation:
        if not span:
            return SourceLocation(None, None, "")
        path = self.file_of(span["source"])
        if path is None:
            return SourceLocation(None, None, "")
        text = self.files[path]
        start = span["start"]
        line = text.count("\n", 0, start) + 1
        line_start = text.rfind("\n", 0, start) + 1
        line_end = text.find("\n", start)
        snippet = text[line_start : line_end if line_end >= 0 else len(text)].strip()
        return SourceLocation(path, line, snippet)


def _literal_value(value: dict):
    (kind, v), = value.items()
    if kind == "Boolean":
        return sp.true if v else sp.false
    if kind == "Integer":
        return sp.Integer(v)
    if kind == "Real":
        if float(v).is_integer() and abs(v) < 2**53:
            return sp.Integer(int(v))
        return sp.Float(repr(float(v)), 17)
    raise TypeError(kind)


class _Converter:
    def __init__(self, model: FlatModel, sources: _SourceMap):
        self.model = model
        self.sources = sources

    def unsupported(self, what: str, span: dict | None) -> ModelError:
        return ModelError(f"unsupported construct: {what}", self.sources.locate(span))

    def convert(self, tree) -> sp.Expr:
        if not isinstance(tree, dict) or len(tree) != 1:
            raise self.unsupported(f"expression {str(tree)[:60]}", None)
        (kind, node), = tree.items()
        span = node.get("span") if isinstance(node, dict) else None
        if kind == "Literal":
            try:
                return _literal_value(node["value"])
            except TypeError as exc:
                raise self.unsupported(f"{exc} literal", span) from None
        if kind == "VarRef":
            name = node["name"]["name"]
            if node.get("subscripts"):
                raise self.unsupported(f"array subscript on '{name}'", span)
            if name == "time":
                return TIME
            if name not in self.model.variables:
                raise self.unsupported(f"reference to '{name}' (not a scalar variable)", span)
            var = self.model.variables[name]
            if var.kind == "constant" and var.binding is not None:
                return var.binding
            return var.symbol
        if kind == "Binary":
            op = node["op"]
            if op not in _BINARY:
                raise self.unsupported(f"operator {op}", span)
            return _BINARY[op](self.convert(node["lhs"]), self.convert(node["rhs"]))
        if kind == "Unary":
            op = node["op"]
            if op not in _UNARY:
                raise self.unsupported(f"operator {op}", span)
            return _UNARY[op](self.convert(node.get("rhs", node.get("arg"))))
        if kind == "BuiltinCall":
            function = node["function"]
            args = node.get("args", [])
            if function == "Der":
                if len(args) != 1 or "VarRef" not in args[0]:
                    raise self.unsupported("der() of an expression", span)
                name = args[0]["VarRef"]["name"]["name"]
                return self.model.der(name)
            if function not in _FUNCTIONS:
                raise self.unsupported(f"built-in {function.lower()}()", span)
            return _FUNCTIONS[function](*(self.convert(a) for a in args))
        if kind == "If":
            pieces = []
            for condition, value in node["branches"]:
                pieces.append((self.convert(value), self.convert(condition)))
            pieces.append((self.convert(node["else_branch"]), sp.true))
            return sp.Piecewise(*pieces)
        if kind == "FunctionCall":
            name = node.get("name", {}).get("name", "?") if isinstance(node.get("name"), dict) else node.get("name")
            raise self.unsupported(f"call of function '{name}'", span)
        raise self.unsupported(f"{kind} expression", span)


def _attribute(tree, converter: _Converter) -> float | None:
    if tree is None:
        return None
    value = converter.convert(tree)
    try:
        return float(value)
    except TypeError:
        return None


def _kind_of(var: dict) -> str:
    variability = var["variability"]
    causality = var["causality"]
    if isinstance(variability, dict):
        (name, _), = variability.items()
        if name == "Parameter":
            return "parameter"
        if name == "Constant":
            return "constant"
        if name == "Discrete":
            return "discrete"
    if isinstance(causality, dict):
        (name, _), = causality.items()
        return name.lower()
    return "local"


def _first_span(var: dict) -> dict | None:
    return var.get("source_span") or var.get("component_ref", {}).get("span")


def _experiment(source: str, model_name: str) -> dict[str, float]:
    """The ``experiment(...)`` annotation of the class, e.g. ``{"StopTime": 10, "Interval": 0.005}``."""
    short = model_name.rsplit(".", 1)[-1]
    match = re.search(
        rf"\b(?:model|block|class)\s+{re.escape(short)}\b(.*?)\bend\s+{re.escape(short)}\s*;",
        source,
        re.S,
    )
    if not match:
        return {}
    annotation = re.search(r"experiment\s*\(([^)]*)\)", match.group(1))
    if not annotation:
        return {}
    values = {}
    for key, value in re.findall(r"(\w+)\s*=\s*([0-9.eE+-]+)", annotation.group(1)):
        try:
            number = float(value)
        except ValueError:
            continue
        if math.isfinite(number):
            values[key] = number
    return values


def _class_description(source: str, model_name: str) -> str:
    short = model_name.rsplit(".", 1)[-1]
    match = re.search(rf"\b(?:model|block|class)\s+{re.escape(short)}\s+\"([^\"]*)\"", source)
    return match.group(1) if match else ""


def load_flat_model(model_file: Path, model_name: str, roots: list[Path]) -> FlatModel:
    """Compile ``model_name`` from ``model_file`` with rumoca and convert it.

    Raises :class:`ModelError` for constructs the exporter does not support:
    when-clauses, algorithms, initial equations, discrete variables, arrays,
    user functions and built-ins outside the continuous set above.

    One pass over rumoca's IR, kept in one function so that each unsupported construct
    is rejected at the place the IR presents it.
    """
    try:
        import rumoca
    except ImportError as exc:  # pragma: no cover - depends on the extra
        from ..shipped import install_extra

        raise ModelError(
            f"rumoca is not installed; install the 'modelica' extra: {install_extra('modelica')}"
        ) from exc
    try:
        session = rumoca.Session(roots=[str(r) for r in roots])
        flat = session.load(str(model_file), model=model_name).to_dict("flat")
    except rumoca.RumocaError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"rumoca could not compile {model_name}: {first}") from None

    sources = _SourceMap(roots)
    sources.add_evidence(flat)

    for what, key in (
        ("when-clause", "when_chains"),
        ("algorithm section", "algorithms"),
        ("initial algorithm", "initial_algorithms"),
        ("initial equation", "initial_equations"),
        ("initial equation", "initial_structured_equations"),
        ("for/if/when equation", "structured_equations"),
    ):
        entries = flat.get(key) or []
        if entries:
            first = entries[0]
            span = first.get("span") if isinstance(first, dict) else None
            raise ModelError(f"unsupported construct: {what}", sources.locate(span))

    model = FlatModel(name=model_name, variables={}, equations=[])
    converter = _Converter(model, sources)

    top_level = {
        name
        for name, var in flat["variables"].items()
        if var["component_ref"]["parts"] and len(var["component_ref"]["parts"]) == 1
    }
    for name, var in flat["variables"].items():
        location = sources.locate(_first_span(var))
        kind = _kind_of(var)
        if kind == "discrete" or var.get("is_discrete_type"):
            raise ModelError(f"unsupported construct: discrete variable '{name}'", location)
        if var.get("dims"):
            raise ModelError(f"unsupported construct: array variable '{name}'", location)
        if kind in ("input", "output") and name not in top_level:
            kind = "local"
        fixed = var.get("fixed")
        model.variables[name] = FlatVariable(
            name=name,
            kind=kind,
            unit=var.get("unit"),
            description=var.get("description") or "",
            start=None,
            fixed=bool(fixed[0]) if isinstance(fixed, list) and fixed else None,
            min=None,
            max=None,
            binding=None,
            location=location,
            protected=bool(var.get("is_protected")),
        )

    # Constants first, since other expressions substitute their values.
    for name, var in flat["variables"].items():
        if model.variables[name].kind == "constant" and var.get("binding"):
            model.variables[name].binding = converter.convert(var["binding"])
    for name, var in flat["variables"].items():
        flat_var = model.variables[name]
        flat_var.min = _attribute(var.get("min"), converter)
        flat_var.max = _attribute(var.get("max"), converter)
        flat_var.start = _attribute(var.get("start"), converter)
        if var.get("binding") is not None and flat_var.kind != "constant":
            flat_var.binding = converter.convert(var["binding"])

    for equation in flat["equations"]:
        location = sources.locate(equation.get("span"))
        residual = converter.convert(equation["residual"])
        model.equations.append(FlatEquation(residual, location, location.snippet))

    defining = _defining_file(model_name, roots) or model_file
    defining_text = defining.read_text(encoding="utf-8")
    model.experiment = _experiment(defining_text, model_name)
    model.description = _class_description(defining_text, model_name)
    return model


def _defining_file(model_name: str, roots: list[Path]) -> Path | None:
    """The file that holds ``model_name`` in a directory-structured package."""
    parts = model_name.split(".")
    for root in roots:
        candidate = Path(root).joinpath(*parts[:-1], parts[-1] + ".mo")
        if candidate.exists():
            return candidate
        package = Path(root).joinpath(*parts, "package.mo")
        if package.exists():
            return package
        single = Path(root).joinpath(*parts[:-1], "package.mo")
        if single.exists():
            return single
    return None
