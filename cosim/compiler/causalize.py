"""Turn the flat residual equations into an explicit, sorted ODE system.

Given residuals ``0 = g(der(x), x, z, u, p, t)`` the exporter needs

    der(x) = f(x, u, p, t),   z = h(x, u, p, t)

evaluated in an order where every right-hand side only uses values already
known. The steps are the classical ones of a Modelica back end:

1. matching: pair every equation with one unknown (a state derivative or an
   algebraic variable) it can be solved for explicitly (Kuhn's augmenting
   paths on the bipartite incidence graph);
2. sorting: strongly connected components of the dependency graph (Tarjan);
   a component with more than one equation is an algebraic loop, which this
   exporter rejects rather than solving it iteratively;
3. solving: each equation, linear in its unknown ``v`` as ``a*v + b = 0``, gives
   ``v = -b/a`` with sympy; ``a`` must not depend on ``v``.

Parameters split in two: those with a literal value (independent, tunable) and
those bound to an expression of other parameters (FMI calculated parameters,
recomputed whenever an independent one changes).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .errors import ModelError
from .flat import TIME, FlatEquation, FlatModel, FlatVariable


@dataclass
class ExplicitSystem:
    """Everything the code generator needs, in evaluation order."""

    model: FlatModel
    parameters: list[FlatVariable]  # independent, with numeric values
    parameter_values: dict[str, float]
    calculated: list[tuple[FlatVariable, sp.Expr]]  # in dependency order
    states: list[FlatVariable]
    inputs: list[FlatVariable]
    outputs: list[FlatVariable]  # algebraic outputs; states that are outputs are in states
    locals: list[FlatVariable]
    assignments: list[tuple[sp.Symbol, sp.Expr]]  # sorted, each uses earlier ones only

    def derivative(self, state: FlatVariable) -> sp.Symbol:
        return self.model.der(state.name)

    def dependencies(self) -> dict[str, list[str]]:
        """For every output and derivative (by name), the states and inputs its value depends
        on directly, through the sorted assignments (FMI 2.0 ModelStructure dependencies)."""
        known = {v.symbol: v.name for v in self.states + self.inputs}
        direct = dict(self.assignments)
        memo: dict = {}

        def of(symbol) -> frozenset:
            if symbol in known:
                return frozenset([known[symbol]])
            if symbol not in memo:
                memo[symbol] = frozenset().union(*(of(s) for s in direct[symbol].free_symbols)) \
                    if symbol in direct else frozenset()
            return memo[symbol]

        order = [v.name for v in self.states + self.inputs]
        result = {v.name: sorted(of(v.symbol), key=order.index) for v in self.outputs}
        for state in self.states:
            result[str(self.derivative(state))] = sorted(of(self.derivative(state)), key=order.index)
            result[state.name] = [state.name]  # a state that is an output is the state itself
        return result


def _numeric(expr: sp.Expr) -> float | None:
    if expr is None:
        return None
    if expr.free_symbols:
        return None
    try:
        return float(expr)
    except TypeError:
        return None


def _sort_parameters(model: FlatModel):
    params = {n: v for n, v in model.variables.items() if v.kind == "parameter"}
    independent: list[FlatVariable] = []
    values: dict[str, float] = {}
    bound: dict[str, FlatVariable] = {}
    for name, var in params.items():
        value = _numeric(var.binding) if var.binding is not None else None
        if var.binding is None:
            value = var.start
        if value is not None:
            independent.append(var)
            values[name] = value
        elif var.binding is None:
            raise ModelError(f"parameter '{name}' has no value", var.location)
        else:
            unknown = [
                s.name for s in var.binding.free_symbols if s.name not in params and s != TIME
            ]
            if unknown:
                raise ModelError(
                    f"parameter '{name}' is bound to non-parameter '{sorted(unknown)[0]}'",
                    var.location,
                )
            bound[name] = var

    ordered: list[tuple[FlatVariable, sp.Expr]] = []
    done = set(values)
    inlined: dict[sp.Symbol, sp.Expr] = {}
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name in done:
            return
        if name in visiting:
            raise ModelError(f"parameter '{name}' depends on itself", bound[name].location)
        visiting.add(name)
        var = bound[name]
        for sym in sorted(var.binding.free_symbols, key=lambda s: s.name):
            if sym.name in bound:
                visit(sym.name)
        visiting.discard(name)
        expression = var.binding.xreplace(inlined)
        inlined[var.symbol] = expression
        ordered.append((var, expression))
        done.add(name)

    for name in bound:
        visit(name)
    return independent, values, ordered


def _linear_coefficient(residual: sp.Expr, unknown: sp.Symbol) -> sp.Expr | None:
    """``a`` if ``residual = a*unknown + b`` with ``a``, ``b`` free of ``unknown``."""
    if unknown not in residual.free_symbols:
        return None
    try:
        coefficient = sp.diff(residual, unknown)
    except Exception:
        return None
    if coefficient == 0 or unknown in coefficient.free_symbols:
        return None
    if isinstance(coefficient, sp.Piecewise) or coefficient.has(sp.Heaviside, sp.DiracDelta):
        return None
    return coefficient


def _match(equations: list[FlatEquation], unknowns: list[sp.Symbol]):
    index = {u: i for i, u in enumerate(unknowns)}
    incidence = []
    solvable = []
    for eq in equations:
        present = sorted((s for s in eq.residual.free_symbols if s in index), key=index.get)
        incidence.append(present)
        solvable.append([u for u in present if _linear_coefficient(eq.residual, u) is not None])

    owner: dict[sp.Symbol, int] = {}

    def augment(e: int, seen: set) -> bool:
        for u in solvable[e]:
            if u in seen:
                continue
            seen.add(u)
            if u not in owner or augment(owner[u], seen):
                owner[u] = e
                return True
        return False

    for e in range(len(equations)):
        if not augment(e, set()):
            eq = equations[e]
            if not incidence[e]:
                raise ModelError("equation has no unknown left to solve for (over-determined)", eq.location)
            names = ", ".join(u.name for u in incidence[e])
            raise ModelError(
                f"equation cannot be solved explicitly for any free unknown among {names} "
                "(nonlinear in each, or all are determined elsewhere)",
                eq.location,
            )
    return {e: u for u, e in owner.items()}, incidence


def _tarjan(nodes: list[int], edges: dict[int, list[int]]) -> list[list[int]]:
    """Strongly connected components in reverse topological order of dependencies."""
    counter = [0]
    stack: list[int] = []
    on_stack: set[int] = set()
    low: dict[int, int] = {}
    number: dict[int, int] = {}
    components: list[list[int]] = []

    def strongconnect(v: int) -> None:
        work = [(v, iter(edges.get(v, [])))]
        number[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        while work:
            node, children = work[-1]
            advanced = False
            for w in children:
                if w not in number:
                    number[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(edges.get(w, []))))
                    advanced = True
                    break
                if w in on_stack:
                    low[node] = min(low[node], number[w])
            if advanced:
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == number[node]:
                component = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.append(w)
                    if w == node:
                        break
                components.append(component)

    for v in nodes:
        if v not in number:
            strongconnect(v)
    return components


def causalize(model: FlatModel) -> ExplicitSystem:
    """Match, sort and solve the flat equations; see the module docstring.

    The steps (parameters, matching, Tarjan's sorting, solving each block) share the
    symbol tables built at the top, which is why they stay in one function.
    """
    parameters, values, calculated = _sort_parameters(model)
    state_names = [n for n in model.variables if n in model.derivatives]
    for name in model.derivatives:
        if name not in model.variables or model.variables[name].kind == "parameter":
            raise ModelError(f"der() of '{name}', which is not a continuous variable")
    states = [model.variables[n] for n in state_names]
    inputs = [v for v in model.variables.values() if v.kind == "input"]
    outputs = [v for v in model.variables.values() if v.kind == "output"]
    locals_ = [
        v
        for v in model.variables.values()
        if v.kind == "local" and v.name not in model.derivatives
    ]

    equations = list(model.equations)
    for var in locals_ + [v for v in outputs if v not in states] + states:
        if var.binding is not None:
            equations.append(FlatEquation(var.symbol - var.binding, var.location, var.location.snippet))

    algebraic_outputs = [v for v in outputs if v.name not in model.derivatives]
    unknowns = [model.der(s.name) for s in states] + [
        v.symbol for v in algebraic_outputs + locals_
    ]
    if len(equations) != len(unknowns):
        raise ModelError(
            f"model {model.name} has {len(equations)} equations for {len(unknowns)} unknowns"
        )
    matching, incidence = _match(equations, unknowns)
    solved_by = {u: e for e, u in matching.items()}
    edges = {
        e: [solved_by[u] for u in incidence[e] if u != matching[e]] for e in range(len(equations))
    }
    order: list[int] = []
    for component in _tarjan(list(range(len(equations))), edges):
        if len(component) > 1:
            first = min(
                component,
                key=lambda e: (str(equations[e].location.file), equations[e].location.line or 0),
            )
            involved = sorted({matching[e].name for e in component})
            raise ModelError(
                f"algebraic loop of {len(component)} equations in {', '.join(involved)}",
                equations[first].location,
            )
        order.extend(component)

    assignments: list[tuple[sp.Symbol, sp.Expr]] = []
    for e in order:
        unknown = matching[e]
        residual = equations[e].residual
        coefficient = _linear_coefficient(residual, unknown)
        rest = residual.xreplace({unknown: sp.Integer(0)})
        assignments.append((unknown, -rest / coefficient))
    return ExplicitSystem(
        model=model,
        parameters=parameters,
        parameter_values=values,
        calculated=calculated,
        states=states,
        inputs=inputs,
        outputs=algebraic_outputs,
        locals=locals_,
        assignments=assignments,
    )
