"""The scenario's estimator as an FMI 2.0 Co-Simulation FMU with no Python at run time.

The FMU is the project's native kernel (``estimators/native/kernel.c``) compiled with the
plant exporter's shared FMI framework (``cosim/compiler/c/``) as a discrete-time model
(``cosim/export/c/estimator.c``): the same C as the in-process native estimator, so both
give the same numbers.

Variables (value references in this order):

parameters (fixed, the scenario's values as start values)
    ``Ts`` (the FMU's only communication step), ``T1``, ``Tc``, ``R``, ``gamma``, ``beta``,
    ``error_floor``, ``posterior`` (1: Eq. 11's error from the updated estimate, 0: the
    innovation), ``discretisation`` (0 euler, 1 substeps, 2 zoh), ``substeps``,
    ``torque_lag`` (s, the current loop's time constant: the filters take the lagged
    torque's mean over each sample, :mod:`estimators.inputs`),
    ``T2_min``, ``T2_max`` (the clipping interval of T2), ``Q[1..5]``, ``P0[1..5]``
    (diagonals), ``NEKFi.T2_initial``; with the shaft identified (``identify: [T2, Tc]``,
    fixed at export) ``Q[6]``, ``P0[6]`` (of psi, the squared resonance), ``Tc_min``,
    ``Tc_max`` and ``NEKFi.Tc_initial``, and ``Tc`` is the assumed value of no member; with
    T1 identified (``identify: [T1, T2]`` or ``[T1, T2, Tc]``, fixed at export) a last ``Q``
    and ``P0`` (of 1/T1), ``T1_min`` and ``T1_max``, and ``T1`` is where every member starts;
inputs
    ``me``, ``w1`` (per unit; the sample at the start of the step), ``NEKFi.reset`` (a
    rising edge above 0.5 resets member i);
outputs (after each step: the estimate of the sample the step started with)
    ``fused.w1 .. fused.T2``, and per member ``NEKFi.w1 .. NEKFi.T2``, ``NEKFi.weight``,
    ``NEKFi.score``; with the shaft identified ``fused.Tc`` and ``NEKFi.Tc`` (s) after each T2,
    with T1 identified ``fused.T1`` and ``NEKFi.T1`` (s) after those;
    with change detection (``changes: detect``, fixed at export, :mod:`estimators.changes`)
    ``change`` (1 at a sample that detected a change of the load and corrected the members,
    -1 at one that re-opened the covariance of 1/T2 for a small change it did not call),
    ``change_onset`` (s) of the last detected change, ``change_T2_before`` (s) the fused T2
    at the onset of the last change or re-opening, and the parameters
    ``changes.threshold``, ``changes.settle`` (s), ``changes.armed_below``,
    ``changes.settled_within``, ``changes.settled_for`` (s),
    ``changes.confirm`` (s), ``changes.repeats``, ``changes.reopen``,
    ``changes.reopen_after`` (s), ``changes.reopen_within`` and ``changes.reopen_hold`` (s);
    the hypotheses' spacing and window are
    fixed at export (they size the detector's state); with the load-step test
    (:mod:`estimators.load_steps`, the default with the shaft identified) the parameters
    ``load_steps.walk``, ``load_steps.threshold``, ``load_steps.settle`` (samples),
    ``load_steps.armed_below`` and ``load_steps.fit_max``, its window and fit window fixed at
    export (they size its state); with the walk of 1/T2 opened (:mod:`estimators.opening`, the
    default with the shaft or T1 identified) ``opening.factor``, ``opening.seconds`` (s) and
    ``opening.informed``.

The number of members is fixed at export, and so are how ``w1`` was measured (``speed``: its
mean over the sample before, an encoder's, or its value at the sample) and a measurement delay
(``delay``, samples the ``w1`` input lags ``me``, from the scenario's sensors; it sizes the
state): the FMU pairs each ``w1`` with the ``me`` of ``delay`` samples before, its outputs are
then the estimate of that earlier sample, and a reset input takes effect at the sample it
rises. A single NEKF is exported as a one-member MNEKF, which computes the same estimate.
"""

from __future__ import annotations

import hashlib
import os
import uuid
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np

import estimators.native as native
from estimators import (ChangeDetection, FilterConfig, LoadSteps, LostMembers, WalkOpening, estimate_fields,
                        member_fields)
from estimators.mnekf import lost_members_of
from estimators.changes import detector_dims
from estimators.config import MAX_TORQUE_LAG
from estimators.layout import STRUCTS, Nested, leaves
from estimators.load_steps import loads_dims
from estimators.results import block_size

from ..compiler.packaging import FRAMEWORK_DIR, FRAMEWORK_FILES, package_fmu
from ..compiler.variables import ScalarVariable, c_double
from ..compiler.model_description import FmuDescription, build_description_xml, model_description_xml

NATIVE_DIR = Path(native.__file__).resolve().parent  # the kernel's C sources, installed with the package
ESTIMATOR_C = Path(__file__).resolve().parent / "c" / "estimator.c"
KERNEL_FILES = ("kernel.c", "kernel.h", "layout.h", "real.h", "constants.h", "zoh_closed_form.h")
SOURCE_FILE = "all.c"
DISCRETISATION_CODES = {"euler": 0, "substeps": 1, "zoh": 2}


class ExportError(Exception):
    """The scenario's estimator cannot be exported; the message says why."""


@dataclass
class EstimatorVariable(ScalarVariable):
    """An FMU variable of the estimator: its outputs change only at the samples."""

    c_name: str = ""  # the VR_* constant of the first of a group, if any

    @property
    def variability(self) -> str:
        return "discrete" if self.kind == "output" else super().variability


@dataclass(frozen=True)
class EstimatorSettings:
    """What the FMU is built from: the estimator's settings, taken from a scenario spec."""

    name: str
    Ts: float
    T1: float
    Tc: float
    R: float
    gamma: float
    beta: float
    error_floor: float
    posterior: bool
    discretisation: str
    substeps: int
    T2_bounds: tuple[float, float]
    Q: tuple[float, ...]
    P0: tuple[float, ...]
    initial_T2: tuple[float, ...]
    joint: bool = False
    Tc_bounds: tuple[float, float] = (1e-4, 0.1)
    motor: bool = False  # T1 identified too
    T1_bounds: tuple[float, float] = (0.1015, 0.406)
    initial_Tc: tuple[float, ...] = ()
    changes: ChangeDetection | None = None  # change detection, or none
    lost_members: LostMembers | None = None  # members the data left behind held at weight 0, or Eq. 12-13 as is
    load_steps: LoadSteps | None = None  # the load-step test, or the load's random walk throughout
    opening: WalkOpening | None = None  # the walk of 1/T2 widened while a member is young, or Q's throughout
    delay: int = 0  # samples the measured w1 lags me (estimators.FilterConfig.delay); sizes the state
    torque_lag: float = 0.0  # the current loop's time constant (s, estimators.FilterConfig.torque_lag)
    speed: str = "sampled"  # "averaged": w1 is the speed's mean over the sample before (FilterConfig.speed)

    @classmethod
    def from_spec(cls, spec, Ts: float) -> "EstimatorSettings":
        if spec.type not in ("MNEKF", "NEKF"):
            raise ExportError(f"estimator {spec.name!r} is an {spec.type}: only NEKF and MNEKF estimators "
                              "are exported (the MMAE and IMM second layers exist in numpy only)")
        delays, lags = spec.filter.candidates()
        if delays is not None or lags is not None:
            which = " and ".join(k for k, v in (("delay", delays), ("torque_lag", lags)) if v is not None)
            raise ExportError(f"estimator {spec.name!r} leaves its {which} to the data (auto): an exported estimator "
                              f"takes them as declared; run the scenario once, and give the {which} its run.json "
                              "found (identification.T2.<name>.searched) in the filter settings")
        config = spec.config(Ts)
        for name, matrix in (("Q", config.Q), ("P0", config.P0)):
            if np.any(matrix != np.diag(np.diag(matrix))):
                raise ExportError(f"estimator {spec.name!r}: filter.{name} must be diagonal to be exported")
        mnekf = spec.type == "MNEKF"
        lo, hi = config.inv_T2_bounds
        initial_T2 = tuple(spec.initial_T2) if mnekf else (float(spec.initial_T2),)
        initial_Tc = config.Tc if spec.initial_Tc is None else spec.initial_Tc  # one for all, or one per member
        initial_Tc = tuple(float(v) for v in np.broadcast_to(np.asarray(initial_Tc, dtype=float), len(initial_T2)))
        return cls(
            name=spec.name, Ts=Ts, T1=config.T1, Tc=config.Tc, R=config.R,
            gamma=spec.gamma if mnekf else 1e5, beta=spec.beta if mnekf else 10.0,
            error_floor=spec.error_floor if mnekf else 1e-12,
            lost_members=lost_members_of(spec.layer(), config) if mnekf else None,
            posterior=(spec.error_source == "posterior") if mnekf else True,
            discretisation=config.discretisation, substeps=int(config.substeps), T2_bounds=(1 / hi, 1 / lo),
            Q=tuple(float(v) for v in config.Q.diagonal()), P0=tuple(float(v) for v in config.P0.diagonal()),
            initial_T2=initial_T2, joint=config.joint, Tc_bounds=config.Tc_bounds,
            motor=config.motor, T1_bounds=config.T1_bounds,
            initial_Tc=initial_Tc if config.joint else (),
            changes=spec.detection(), load_steps=config.load_steps, opening=config.opening, delay=config.delay,
            torque_lag=config.torque_lag, speed=config.speed,
        )

    @property
    def n(self) -> int:
        return len(self.initial_T2)

    @property
    def identify(self) -> tuple[str, ...]:
        """What the exported filters identify (``FilterConfig.identify``)."""
        return ("T1",) * self.motor + ("T2",) + ("Tc",) * self.joint

    @property
    def states(self) -> int:
        return 5 + int(self.joint) + int(self.motor)


def variables(settings: EstimatorSettings) -> tuple[list[EstimatorVariable], dict[str, int], int]:
    """The published variables, the VR_* constants and the total number of reals (with the
    internal state after the published ones)."""
    out: list[EstimatorVariable] = []
    constants: dict[str, int] = {}

    def add(name, kind, start=None, unit=None, description="", low=None, constant=None):
        if constant:
            constants[constant] = len(out)
        out.append(EstimatorVariable(name=name, vr=len(out), kind=kind, start=start, unit=unit,
                                     description=description, min=low))

    s = settings
    add("Ts", "fixed", s.Ts, "s", "sampling time, the FMU's only communication step", 0.0, "VR_SAMPLE_TIME")
    add("T1", "fixed", s.T1, "s", "motor time constant", 0.0, "VR_T1")
    add("Tc", "fixed", s.Tc, "s", "shaft time constant", 0.0, "VR_TC")
    add("R", "fixed", s.R, "1", "variance of the w1 measurement noise (pu^2)", 0.0, "VR_R")
    add("gamma", "fixed", s.gamma, "1", "learning coefficient of Eq. (11)", 0.0, "VR_GAMMA")
    add("beta", "fixed", s.beta, "1/s", "forgetting coefficient of Eq. (11)", 0.0, "VR_BETA")
    add("error_floor", "fixed", s.error_floor, "1", "added to the accumulated errors before Eq. (12)", 0.0,
        "VR_ERROR_FLOOR")
    add("posterior", "fixed", 1.0 if s.posterior else 0.0, "1",
        "1: Eq. (11) uses y - w1(k|k); 0: the innovation y - w1(k|k-1)", 0.0, "VR_POSTERIOR")
    add("discretisation", "fixed", float(DISCRETISATION_CODES[s.discretisation]), "1",
        "0 euler (Eq. 9), 1 substeps, 2 zoh (exact zero-order hold)", 0.0, "VR_DISCRETISATION")
    add("substeps", "fixed", float(s.substeps), "1", "Euler sub-steps per Ts (discretisation 1)", 1.0, "VR_SUBSTEPS")
    add("torque_lag", "fixed", s.torque_lag, "s", "time constant of the current loop between me and the motor's "
        "torque, 0 none (the filters take the lagged torque's mean over each sample)", 0.0, "VR_TORQUE_LAG")
    add("T2_min", "fixed", s.T2_bounds[0], "s", "the estimates of T2 are clipped into [T2_min, T2_max]", 0.0,
        "VR_T2_MIN")
    add("T2_max", "fixed", s.T2_bounds[1], "s", "", 0.0, "VR_T2_MAX")
    if s.joint:
        add("Tc_min", "fixed", s.Tc_bounds[0], "s", "the shaft's time constant is kept inside [Tc_min, Tc_max] "
            "(through its resonance psi)", 0.0, "VR_TC_MIN")
        add("Tc_max", "fixed", s.Tc_bounds[1], "s", "", 0.0, "VR_TC_MAX")
    if s.motor:
        add("T1_min", "fixed", s.T1_bounds[0], "s", "the motor's time constant is kept inside [T1_min, T1_max] "
            "(through 1/T1)", 0.0, "VR_T1_MIN")
        add("T1_max", "fixed", s.T1_bounds[1], "s", "", 0.0, "VR_T1_MAX")
    states = ("w1", "w2", "ms", "mL", "1/T2") + ("psi = (1/T1 + 1/T2)/Tc",) * s.joint + ("1/T1",) * s.motor
    for i, value in enumerate(s.Q):
        add(f"Q[{i + 1}]", "fixed", value, None, f"process noise variance of {states[i]}", 0.0,
            "VR_Q" if i == 0 else None)
    for i, value in enumerate(s.P0):
        add(f"P0[{i + 1}]", "fixed", value, None, f"initial variance of {states[i]}", 0.0,
            "VR_P0" if i == 0 else None)
    for i, value in enumerate(s.initial_T2):
        add(f"NEKF{i + 1}.T2_initial", "fixed", value, "s", f"initial load time constant of member {i + 1}", 0.0,
            "VR_T2_INITIAL" if i == 0 else None)
    for i, value in enumerate(s.initial_Tc):
        add(f"NEKF{i + 1}.Tc_initial", "fixed", value, "s", f"initial shaft time constant of member {i + 1}", 0.0,
            "VR_TC_INITIAL" if i == 0 else None)
    add("me", "input", 0.0, "1", "electromagnetic torque of the sample (pu)", constant="VR_ME")
    add("w1", "input", 0.0, "1", "measured motor speed of the sample (pu)", constant="VR_W1")
    for i in range(s.n):
        add(f"NEKF{i + 1}.reset", "input", 0.0, "1", f"a rising edge above 0.5 resets member {i + 1}",
            constant="VR_RESET" if i == 0 else None)
    for field in estimate_fields(s.identify):
        add(f"fused.{field}", "output", None, "s" if field in ("T1", "T2", "Tc") else "1",
            f"fused estimate of {field} (Eq. 14)", constant="VR_OUTPUTS" if field == "w1" else None)
    for i in range(s.n):
        for field in member_fields(s.identify):
            add(f"NEKF{i + 1}.{field}", "output", None, "s" if field in ("T1", "T2", "Tc") else "1",
                f"member {i + 1}: {field}")
    n, states = s.n, s.states
    sizes = [("VR_BLOCK", block_size(n, states)), ("VR_RESET_PREVIOUS", n), ("VR_SAMPLE", 1)]
    if s.changes is not None:
        add("change", "output", None, "1", "1 at a sample that detected a change of the load (members corrected), "
            "-1 at one that re-opened the covariance of 1/T2 for a small change",
            constant="VR_CHANGE")
        add("change_onset", "output", None, "s", "where the last detected change began (0 before one)",
            constant="VR_CHANGE_ONSET")
        add("change_T2_before", "output", None, "s", "the fused T2 at the onset of the last change or re-opening",
            constant="VR_CHANGE_T2_BEFORE")
        c = s.changes
        for name, value, unit, text in (
                ("threshold", c.threshold, "1", "the GLR level every member must exceed"),
                ("settle", c.settle, "s", "a hypothesised onset detects once it is this old"),
                ("armed_below", c.armed_below, "1", "the test runs once a member's P(1/T2) < armed_below P0"),
                ("settled_within", c.settled_within, "1", "... and once the fused T2 moved by less than this "
                 "fraction of itself over each of the last settled_for seconds"),
                ("settled_for", c.settled_for, "s", "... (whole seconds, checked every second)"),
                ("confirm", c.confirm, "s", "detections this close or closer form a chain"),
                ("repeats", float(c.repeats), "1", "a chain of more detections stops the detection (a misfit)"),
                ("reopen", c.reopen, "1", "a GLR level below threshold that re-opens P(1/T2) for a small change"),
                ("reopen_after", c.reopen_after, "s", "... of a hypothesised onset at least this old"),
                ("reopen_within", c.reopen_within, "1", "... whose every jump of 1/T2 is within this fraction of it"),
                ("reopen_hold", c.reopen_hold, "s", "... seen so at every sample for this long")):
            add(f"changes.{name}", "fixed", value, unit, text, 0.0, f"VR_CHANGES_{name.upper()}")
    if s.lost_members is not None:
        lm = s.lost_members
        for name, value, unit, text in (
                ("window", lm.window, "s", "a member's innovation log-likelihood is kept over about this long"),
                ("margin", lm.margin, "1", "a member is lost where the best is more likely by more than exp(margin)"),
                ("spread", lm.spread, "1", "... its T2 (Tc, T1) more than this fraction from the best's"),
                ("converged", lm.converged, "1", "... once the best's P(1/T2) is below this fraction of P0")):
            add(f"lost_members.{name}", "fixed", value, unit, text, 0.0, f"VR_LOST_{name.upper()}")
    if s.opening is not None:
        o = s.opening
        for name, value, unit, text in (
                ("factor", o.factor, "1", "the random walk of 1/T2 widened by this while a member is young"),
                ("seconds", o.seconds, "s", "... for this long, then narrowed back to Q over as long again"),
                ("informed", o.informed, "1", "... from when P(1/T2) first fell below this fraction of P0")):
            add(f"opening.{name}", "fixed", value, unit, text, 0.0, f"VR_OPENING_{name.upper()}")
    if s.load_steps is not None:
        ls = s.load_steps
        for name, value, unit, text in (
                ("walk", ls.walk, "1", "the load torque's random walk once the test is armed (pu^2 per sample)"),
                ("threshold", ls.threshold, "1", "the GLR level of a load step"),
                ("settle", float(ls.settle), "1", "a hypothesised step detects once it is this many samples old"),
                ("armed_below", ls.armed_below, "1", "the test arms once P(1/T2), P(psi) and P(1/T1) < armed_below P0"),
                ("fit_max", ls.fit_max, "1", "a step is found only where the mean NIS before it was at most this")):
            add(f"load_steps.{name}", "fixed", value, unit, text, 0.0, f"VR_LOADS_{name.upper()}")
    internal = len(out)
    constants["VR_INTERNAL"] = internal
    position = internal
    for name, size in sizes:
        constants[name] = position
        position += size
    for struct, prefix, dims in state_parts(settings):  # the kernel's state, as the layout declares it
        for path, _, shape in leaves(struct, dims):
            constants[state_constant(prefix, path)] = position
            position += int(np.prod(shape))
    return out, constants, position


def state_parts(settings: EstimatorSettings) -> list[tuple[str, str, dict]]:
    """The kernel's state structs of the estimator (:mod:`estimators.layout`), each with the
    prefix of its value-reference constants and its dimensions."""
    n, s = settings.n, settings.states
    config = FilterConfig(T1=settings.T1, Tc=settings.Tc, Ts=settings.Ts, identify=settings.identify,
                          load_steps=settings.load_steps, Tc_bounds=settings.Tc_bounds, T1_bounds=settings.T1_bounds,
                          delay=settings.delay, torque_lag=settings.torque_lag, speed=settings.speed)
    parts = [("mnekf_bank", "BANK", {"filters": n, "states": s})]
    if settings.changes is not None:
        parts.append(("mnekf_detector", "DETECTOR", detector_dims(settings.changes, config, n, 1)))
    if settings.load_steps is not None:
        parts.append(("mnekf_loads", "LOADS", loads_dims(settings.load_steps, n, s, settings.changes is not None)))
    # always: the torque_lag parameter may be set to more than 0 at run time
    parts.append(("mnekf_inputs", "INPUTS", {"runs": 1, "delay": settings.delay}))
    return parts


def state_constant(prefix: str, path: str) -> str:
    """``VR_DETECTOR_GLR_ONSET`` for the array ``glr.onset`` of the part ``DETECTOR``."""
    return f"VR_{prefix}_{path.replace('.', '_').upper()}"


def _state_c(settings: EstimatorSettings) -> list[str]:
    """The generated C that binds the kernel's state structs onto the FMU's reals and starts
    every array at its declared initial value."""
    fields = {"BANK": "bank", "DETECTOR": "detector", "LOADS": "loads", "INPUTS": "inputs"}
    bind, start = [], []
    for struct, prefix, dims in state_parts(settings):
        target = f"e->{fields[prefix]}"
        for dim in STRUCTS[struct].dims:
            bind.append(f"    {target}.{dim} = {int(dims[dim])};")
        for nested in (f for f in STRUCTS[struct].fields if isinstance(f, Nested)):
            bind += [f"    {target}.{nested.name}.{dim} = {int(dims[dim])};" for dim in STRUCTS[nested.struct].dims]
        for path, array, shape in leaves(struct, dims):
            constant = state_constant(prefix, path)
            bind.append(f"    {target}.{path} = r + {constant};")
            if array.initial != 0.0:
                start.append(f"    for (i = 0; i < {int(np.prod(shape))}; i++) r[{constant} + i] = {c_double(array.initial)};")
    return (["/* The kernel's state structs on r[] (generated from estimators/layout.py). */",
             "static void bind_state(double *r, mnekf_estimator *e)", "{", *bind, "}", "",
             "/* Every array of the state at its declared initial value (after r[] was zeroed). */",
             "static void initial_state(double *r)", "{", "    int i;" if start else "", *start,
             "    (void)r;" if not start else "", "}", ""])


def _model_c(settings: EstimatorSettings, published, constants, total: int, guid: str, identifier: str) -> str:
    kinds = {"fixed": "KIND_FIXED_PARAMETER", "input": "KIND_INPUT", "output": "KIND_OUTPUT"}
    rows = [f'    {{"{v.name}", {kinds[v.kind]}, {int(v.min is not None)}, {c_double(v.min or 0.0)}, 0, 0.0}},'
            for v in published]
    rows += [f'    {{"internal[{i}]", KIND_LOCAL, 0, 0.0, 0, 0.0}},' for i in range(total - len(published))]
    starts = [f"    r[{v.vr}] = {c_double(v.start)};" for v in published if v.start is not None]
    lines = [
        f"/* The estimator {settings.name} ({settings.n} members) as a discrete-time FMU model; generated by",
        " * cosim export-estimator. The model's code is estimator.c; the estimation is kernel.c. */",
        '#include "fmi2_framework.h"',
        "",
        f'#define MODEL_IDENTIFIER_STRING "{identifier}"',
        f'#define MODEL_GUID "{guid}"',
        "#define MODEL_DISCRETE 1",
        f"#define N_MEMBERS {settings.n}",
        f"#define N_X {settings.states} /* the filters' states: 5, one more with the shaft identified, one with T1 */",
        f"#define SHAFT_IDENTIFIED {int(settings.joint)} /* psi at index 5 */",
        f"#define MOTOR_IDENTIFIED {int(settings.motor)} /* 1/T1 last */",
        f"#define N_REALS {total}",
        "#define N_STATES 0",
        f"#define MEASUREMENT_DELAY {settings.delay} /* samples w1 lags me: each w1 is paired with the me of its sample */",
        f"#define MAX_TORQUE_LAG {c_double(MAX_TORQUE_LAG)} /* s, estimators.config.MAX_TORQUE_LAG */",
        f"#define SPEED_AVERAGED {int(settings.speed == 'averaged')} /* 1: w1 is the mean over the sample before */",
    ]
    if settings.lost_members is not None:
        lines.append("#define LOST_MEMBERS 1 /* members the data left behind held at weight 0 */")
    if settings.opening is not None:
        lines.append("#define OPENING 1 /* the walk of 1/T2 widened while a member is young */")
    if settings.changes is not None:
        counts = settings.changes.samples(settings.Ts)
        lines += ["#define CHANGE_DETECTION 1", f"#define SPACING_SAMPLES {counts['spacing']}",
                  f"#define HYPOTHESES {counts['hypotheses']}"]
    if settings.load_steps is not None:
        lines += ["#define LOAD_STEPS 1", f"#define LOAD_WINDOW {settings.load_steps.window}",
                  f"#define LOAD_FIT_WINDOW {settings.load_steps.fit_window}"]
    lines += [f"#define {name} {value}" for name, value in sorted(constants.items(), key=lambda kv: kv[1])]
    lines += [
        "#define VR_INTERNAL_STEP VR_SAMPLE_TIME /* no integrator: fmi2DoStep calls model_step */",
        "",
        "static const unsigned int STATE_VRS[1] = {0};",
        "static const unsigned int DERIVATIVE_VRS[1] = {0};",
        "static const fmu_variable_t VARIABLES[N_REALS] = {",
        *rows,
        "};",
        "",
        "/* The kernel's functions are this FMU's own: hidden, so that only the fmi2* functions are",
        " * exported (two estimator FMUs loaded into one process with RTLD_GLOBAL would otherwise",
        " * interpose each other's mnekf_* symbols). Compilers without the pragma export nothing but",
        " * what is marked for export (MSVC) or ignore it. The C library's headers come first: their",
        " * declarations must keep the default visibility. */",
        "#include <math.h>",
        "#include <stdio.h>",
        "#include <string.h>",
        "#if defined(__GNUC__) || defined(__clang__)",
        "#pragma GCC visibility push(hidden)",
        "#endif",
        '#include "kernel.c"',
        "#if defined(__GNUC__) || defined(__clang__)",
        "#pragma GCC visibility pop",
        "#endif",
        "",
        *_state_c(settings),
        '#include "estimator.c"',
        "",
        "static void model_start_values(double *r)",
        "{",
        *starts,
        "}",
        "",
    ]
    return "\n".join(lines)


def _generation_tool() -> str:
    try:
        version = metadata.version("mnekf-cosim")
    except metadata.PackageNotFoundError:
        version = "unknown"
    return f"mnekf-cosim {version} (cosim export-estimator, native kernel)"


def generate_sources(settings: EstimatorSettings, identifier: str = "MNEKF") -> dict[str, str]:
    """Every text file of the FMU (path in the zip -> content)."""
    if not identifier.isidentifier():
        raise ExportError(f"model identifier {identifier!r} is not a C identifier")
    published, constants, total = variables(settings)
    placeholder = "@GUID@"
    description = model_description_xml(FmuDescription(
        model_name=f"{identifier}Estimator", identifier=identifier, guid=placeholder,
        description=f"{settings.name}: MNEKF of {settings.n} NEKFs (Wrobel et al., Energies 2026), native kernel"
                    + (f", {', '.join(settings.identify)} identified" if settings.joint or settings.motor else ""),
        generation_tool=_generation_tool(), layout=published, experiment={"Interval": settings.Ts},
        source_file=SOURCE_FILE, variable_step=False,
        # a sampled estimator: its outputs change in doStep, none follows an input directly
        dependencies={v.name: [] for v in published if v.kind == "output"},
    ))
    files = {
        "sources/model.c": _model_c(settings, published, constants, total, placeholder, identifier),
        "sources/estimator.c": ESTIMATOR_C.read_text(encoding="utf-8"),
        "sources/" + SOURCE_FILE: ("/* The FMU's single translation unit: the model (with the kernel), then the "
                                   "shared framework. */\n#include \"model.c\"\n#include \"fmi2_framework.c\"\n"),
        "sources/buildDescription.xml": build_description_xml(identifier, SOURCE_FILE),
    }
    for name in KERNEL_FILES:
        files["sources/" + name] = (NATIVE_DIR / name).read_text(encoding="utf-8")
    for name in FRAMEWORK_FILES:
        files["sources/" + name] = (FRAMEWORK_DIR / name).read_text(encoding="utf-8")
    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(name.encode() + files[name].encode())
    digest.update(description.encode())
    guid = "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=4)) + "}"
    files = {name: text.replace(placeholder, guid) for name, text in files.items()}
    files["modelDescription.xml"] = description.replace(placeholder, guid)
    return files


def build_native(settings: EstimatorSettings, output: Path, identifier: str = "MNEKF") -> Path:
    """Generate, compile and zip the native estimator FMU."""
    # the kernel's own flags (MNEKF_CFLAGS, see estimators/native/build.py): the FMU rounds as
    # the in-process estimator does, whatever the build
    return package_fmu(generate_sources(settings, identifier), Path(output),
                       extra_flags=os.environ.get("MNEKF_CFLAGS", ""))
