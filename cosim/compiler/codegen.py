"""Generate the per-model C file from an explicit system.

The generated ``model.c`` holds only what is particular to one model: the
table of its scalar variables (names, kinds, ranges), their start values, the
calculated parameters and one function that evaluates all derivatives and
algebraic variables from states, inputs, parameters and time. Everything else
(the FMI 2.0 API, the fixed-step RK4 integrator, state serialisation, logging)
is the shared framework in ``c/fmi2_framework.c``.

Every right-hand side is expressed in the knowns (states, inputs, parameters,
time) by substituting the earlier assignments, and then printed through
sympy's C99 printer after common-subexpression elimination.
"""

from __future__ import annotations

import re

import sympy as sp
from sympy.printing.c import C99CodePrinter

from .causalize import ExplicitSystem
from .variables import ScalarVariable, c_double
from .flat import TIME

# Kinds of variables, the same constants as in fmi2_framework.h.
KINDS = {
    "tunable": "KIND_TUNABLE_PARAMETER",
    "fixed": "KIND_FIXED_PARAMETER",
    "calculated": "KIND_CALCULATED_PARAMETER",
    "state": "KIND_STATE",
    "derivative": "KIND_DERIVATIVE",
    "input": "KIND_INPUT",
    "output": "KIND_OUTPUT",
    "local": "KIND_LOCAL",
}

INTERNAL_STEP_NAME = "internalStepSize"


def c_identifier(name: str) -> str:
    body = re.sub(r"[^0-9A-Za-z_]", "_", name.replace("der(", "der_").rstrip(")"))
    return "v_" + body


class _Printer(C99CodePrinter):
    """C99 with literals printed so that they round-trip to the same double."""

    def _print_Float(self, expr):
        return c_double(float(expr))

    def _print_Rational(self, expr):
        return f"({c_double(float(expr.p))}/{c_double(float(expr.q))})"

    def _print_Integer(self, expr):
        return c_double(float(expr))

    def _print_sign(self, expr):
        arg = self._print(expr.args[0])
        return f"(({arg} > 0.0) - ({arg} < 0.0))"


def build_layout(system: ExplicitSystem, internal_step: float) -> list[ScalarVariable]:
    """The FMU's variables in value-reference order: parameters, states, inputs, outputs,
    the derivatives and the internal step (one ``add`` per group, hence its length)."""
    layout: list[ScalarVariable] = []

    def add(var, kind, start=None, name=None, **extra):
        layout.append(
            ScalarVariable(
                name=name or var.name,
                vr=len(layout),
                kind=kind,
                start=start,
                unit=var.unit,
                description=var.description,
                min=var.min,
                max=var.max,
                **extra,
            )
        )

    for var in system.parameters:
        add(var, "tunable", system.parameter_values[var.name])
    for var, _ in system.calculated:
        add(var, "calculated")
    first_state = len(layout)
    for var in system.states:
        add(
            var,
            "state",
            var.start if var.start is not None else 0.0,
            is_output=var.kind == "output",
        )
    for i, var in enumerate(system.states):
        derivative_unit = None
        if var.unit in ("1", None):
            derivative_unit = "1/s"
        layout.append(
            ScalarVariable(
                name=f"der({var.name})",
                vr=len(layout),
                kind="derivative",
                start=None,
                unit=derivative_unit,
                description=f"Time derivative of {var.name}",
                state_index=first_state + i + 1,
            )
        )
    for var in system.inputs:
        add(var, "input", var.start if var.start is not None else 0.0)
    for var in system.outputs:
        add(var, "output")
    for var in system.locals:
        add(var, "local")
    layout.append(
        ScalarVariable(
            name=INTERNAL_STEP_NAME,
            vr=len(layout),
            kind="fixed",
            start=internal_step,
            unit="s",
            description="Step size of the FMU's internal fixed-step RK4 integrator",
            min=1e-9,
        )
    )
    return layout


def _function(printer, name: str, reads, writes, header: str) -> str:
    """A C function reading ``reads`` (symbol, vr) and assigning ``writes`` (vr, label, expr)."""
    exprs = [expr for _, _, expr in writes]
    temporaries, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t_"), order="none")
    used = set()
    for expr in [e for _, e in temporaries] + list(reduced):
        used |= expr.free_symbols
    lines = [header, "{"]
    for symbol, vr in reads:
        if symbol in used:
            lines.append(f"    const double {c_identifier(symbol.name)} = r[{vr}];")
    if name == "model_evaluate" and TIME not in used:
        lines.append("    (void)time;")
    rename = {s: sp.Symbol(c_identifier(s.name)) for s, _ in reads}
    for symbol, expr in temporaries:
        lines.append(f"    const double {symbol} = {printer.doprint(expr.xreplace(rename))};")
    for (vr, label, _), expr in zip(writes, reduced):
        lines.append(f"    r[{vr}] = {printer.doprint(expr.xreplace(rename))}; /* {label} */")
    lines.append("}")
    return "\n".join(lines)


def generate_model_c(system: ExplicitSystem, layout: list[ScalarVariable], guid: str, identifier: str) -> str:
    """The model's C file over the shared framework: the sections of the file in order
    (reads, calculated parameters, derivatives, outputs), printed as one template."""
    printer = _Printer()
    vr_of = {v.name: v.vr for v in layout}
    param_reads = [(var.symbol, vr_of[var.name]) for var in system.parameters]
    calculated_writes = [
        (vr_of[var.name], var.name, expression) for var, expression in system.calculated
    ]

    known_reads = (
        param_reads
        + [(var.symbol, vr_of[var.name]) for var, _ in system.calculated]
        + [(var.symbol, vr_of[var.name]) for var in system.states]
        + [(var.symbol, vr_of[var.name]) for var in system.inputs]
    )
    substituted: dict[sp.Symbol, sp.Expr] = {}
    evaluate_writes = []
    for unknown, expression in system.assignments:
        full = expression.xreplace(substituted)
        substituted[unknown] = full
        evaluate_writes.append((vr_of[unknown.name], unknown.name, full))
    evaluate_writes.sort(key=lambda w: w[0])

    n_states = len(system.states)
    states = [v for v in layout if v.kind == "state"]
    derivatives = [v for v in layout if v.kind == "derivative"]
    table = []
    for v in layout:
        has_min = v.min is not None
        has_max = v.max is not None
        table.append(
            f'    {{"{v.name}", {KINDS[v.kind]}, {int(has_min)}, {c_double(v.min) if has_min else "0.0"}, '
            f'{int(has_max)}, {c_double(v.max) if has_max else "0.0"}}},'
        )
    starts = [
        f"    r[{v.vr}] = {c_double(v.start)}; /* {v.name} */" for v in layout if v.start is not None
    ]
    internal = vr_of[INTERNAL_STEP_NAME]
    text = f"""/* Generated by mnekf-cosim from the Modelica model {system.model.name}. Do not edit:
 * rebuild with `cosim build-fmu`. This file holds the model; the FMI 2.0 Co-Simulation
 * interface and the integrator are in fmi2_framework.c. */

#include "fmi2_framework.h"

#define MODEL_IDENTIFIER_STRING "{identifier}"
#define MODEL_GUID "{guid}"
#define N_REALS {len(layout)}
#define N_STATES {n_states}
#define VR_INTERNAL_STEP {internal}

static const unsigned int STATE_VRS[N_STATES > 0 ? N_STATES : 1] = {{{", ".join(str(v.vr) for v in states) or "0"}}};
static const unsigned int DERIVATIVE_VRS[N_STATES > 0 ? N_STATES : 1] = {{{", ".join(str(v.vr) for v in derivatives) or "0"}}};

static const fmu_variable_t VARIABLES[N_REALS] = {{
{chr(10).join(table)}
}};

static void model_start_values(double r[])
{{
{chr(10).join(starts)}
}}

{_function(printer, "model_calculated_parameters", param_reads, calculated_writes, "static void model_calculated_parameters(double r[])")}

{_function(printer, "model_evaluate", known_reads, evaluate_writes, "static void model_evaluate(double r[], double time)")}
"""
    return text.replace("{\n}", "{\n    (void)r;\n}")
