"""The scenario schema: one YAML document describing a whole run, as pydantic models.

Top-level keys (all documented in the documentation's "Scenario files" section):

``name``, ``description``, ``T2N`` (s), ``step`` (Ts, s), ``duration`` (s, a multiple of
``step``), ``plant`` (an FMU or a recording), ``signals``, ``truth``, ``noise``,
``estimators``, ``connections``, ``outputs``.

Load time constants may be written in seconds (``0.609``) or as multiples of T2N
(``3 T2N``, ``"3*T2N"``). Paths are relative to the scenario file.

Validation (:mod:`cosim.scenario.load`) reports every problem as a
:class:`~cosim.scenario.source.ScenarioError` naming the file, the key path and its line,
and what was expected; the error locations are derived from this schema
(:mod:`cosim.scenario.locate`).
"""

from __future__ import annotations

import ast
import math
import operator
import re
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationInfo,
    field_validator,
    model_validator,
)

import numpy as np

from estimators import (IMM, MMAE, MNEKF, NEKF, ChangeDetection, FilterConfig, InputSearch, LoadSteps, LostMembers,
                        Reset, SecondLayer, ShaftCheck, WalkOpening)
from estimators.config import MAX_DELAY, MAX_TORQUE_LAG
from estimators.input_search import DELAYS, LAGS
from estimators.shaft_check import TOLERANCE as SHAFT_TOLERANCE

DEFAULT_T2N = 0.203
_MULTIPLE = re.compile(r"^\s*([-+0-9.eE]+)\s*\*?\s*T2N\s*$")


def resolve_time_constant(value: Any, T2N: float) -> float:
    """Seconds from ``0.609`` or ``"3 T2N"``; raises ValueError with the expected form."""
    if isinstance(value, bool):
        raise ValueError("expected a time constant in seconds or 'x T2N'")
    if isinstance(value, (int, float)):
        number = float(value)
    elif isinstance(value, str):
        match = _MULTIPLE.match(value)
        try:
            number = float(match.group(1)) * T2N if match else float(value)
        except ValueError:
            raise ValueError(f"expected a time constant in seconds or 'x T2N', got {value!r}") from None
    else:
        raise ValueError(f"expected a time constant in seconds or 'x T2N', got {value!r}")
    if not math.isfinite(number) or number <= 0:
        raise ValueError(f"expected a time constant > 0, got {value!r}")
    return number


def _T2N(info: ValidationInfo) -> float:
    return (info.context or {}).get("T2N", DEFAULT_T2N)


class Strict(BaseModel):
    # The attribute docstrings are the keys' documentation (:func:`key_descriptions`), read
    # when the documentation is built: pydantic's use_attribute_docstrings would parse this
    # module's source at every import, a tenth of what loading a scenario costs.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False, allow_inf_nan=False)


def _not_a_boolean(value):
    """``true`` is no duration: pydantic would read a YAML boolean as 1.0."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got a boolean ({str(value).lower()})")
    return value


PositiveFloat = Annotated[float, BeforeValidator(_not_a_boolean), Field(gt=0, allow_inf_nan=False)]
Finite = Annotated[float, BeforeValidator(_not_a_boolean), Field(allow_inf_nan=False)]
TimeConstant = Annotated[Any, Field(description="seconds or 'x T2N'")]


# -- signals -----------------------------------------------------------------------


class ConstantSignal(Strict):
    type: Literal["constant"]
    """`constant`: one value for the whole run."""
    value: Finite
    """The value (per unit)."""


def _increasing_times(points):
    times = [t for t, _ in points]
    if times != sorted(times):
        raise ValueError("the times must be in increasing order")
    return points


class StepsSignal(Strict):
    type: Literal["steps"]
    """`steps`: a value held from each listed time on."""
    steps: Annotated[
        list[tuple[Annotated[float, Field(ge=0, allow_inf_nan=False)], Finite]],
        Field(min_length=1),
        AfterValidator(_increasing_times),
    ]
    """`[[t, v], ...]`: from time t (s) on, the value v; times increasing."""
    initial: Finite = 0.0
    """The value before the first step."""


class TableSignal(Strict):
    type: Literal["table"]
    """`table`: piecewise linear between points."""
    points: Annotated[list[tuple[Finite, Finite]], Field(min_length=1), AfterValidator(_increasing_times)]
    """`[[t, v], ...]`, times increasing; held constant outside them."""


class RampSignal(Strict):
    type: Literal["ramp"]
    """`ramp`: a straight line between two times."""
    slope: Finite
    """Slope (per unit per second)."""
    start: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    """Time the ramp starts (s)."""
    stop: Annotated[float, Field(gt=0)] = math.inf
    """Time the ramp stops and its value is held (s)."""
    offset: Finite = 0.0
    """Value before the start."""


class ReversalSignal(Strict):
    type: Literal["reversal"]
    """`reversal`: speed reversals +amplitude / -amplitude."""
    amplitude: Finite
    """The reversal's level (per unit)."""
    period: PositiveFloat
    """Time between two reversals (s)."""
    start: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    """Time of the first change (s)."""
    ramp_time: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    """Time each change takes, as a ramp (s); 0 for steps."""
    cycles: PositiveFloat | None = None
    """Number of half periods, then the signal holds (default: the whole run)."""

    @model_validator(mode="after")
    def _ramp_fits(self):
        if self.ramp_time > self.period / 2:
            raise ValueError("ramp_time must not exceed half the period")
        return self


class CsvSignal(Strict):
    type: Literal["csv"]
    """`csv`: a column of a CSV file."""
    file: str
    """The CSV file, relative to the scenario file (a header row)."""
    time_column: str = "time"
    """Its column of times (s)."""
    value_column: str
    """Its column of values."""
    interpolation: Literal["linear", "previous"] = "linear"
    """`linear` between the file's times, or `previous` (held)."""


class ExternalSignal(Strict):
    """A signal the host sets when the scenario runs as a system FMU (``cosim export-system``);
    ``cosim run`` holds it at ``start``."""

    type: Literal["external"]
    """`external`: an input of the system FMU (`cosim export-system`), set by its importer."""
    start: Finite = 0.0
    """Its value before the importer sets it."""


Signal = Annotated[
    Union[ConstantSignal, StepsSignal, TableSignal, RampSignal, ReversalSignal, CsvSignal, ExternalSignal],
    Field(discriminator="type"),
]


# -- plant -------------------------------------------------------------------------


_OPERATORS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
              ast.Pow: operator.pow, ast.USub: operator.neg, ast.UAdd: operator.pos}


def _arithmetic(value):
    """``1/151.8``, ``3.3*2``: a number written as arithmetic on numbers (+ - * / ** and
    parentheses, nothing else), so that a unit conversion can be written as it is derived."""
    if not isinstance(value, str):
        return _not_a_boolean(value)

    def evaluate(node):
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            return float(node.value)
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](evaluate(node.left), evaluate(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](evaluate(node.operand))
        raise ValueError

    try:
        return evaluate(ast.parse(value.strip(), mode="eval").body)
    except (ValueError, SyntaxError, ZeroDivisionError, OverflowError, TypeError, RecursionError):
        raise ValueError(f"expected a number or arithmetic on numbers such as 1/151.8, got {value!r}") from None


Scalar = Annotated[float, BeforeValidator(_arithmetic), Field(allow_inf_nan=False)]


class Mapping(Strict):
    """A scaled connection: ``target = scale * source + offset`` (units and names); ``scale``
    and ``offset`` may be written as arithmetic (``scale: 1/151.8``)."""

    source: str
    """The FMU variable (an input's source: a bus name) this maps."""
    scale: Scalar = 1.0
    """Factor from the FMU's value to the bus (per unit); arithmetic allowed (`1/151.8`)."""
    offset: Scalar = 0.0
    """Added after the scale."""
    unit: str | None = None  # the FMU variable's unit when its FMU declares none (rad/s, rpm, N.m)
    """The FMU variable's unit when its FMU declares none (`rad/s`, `rpm`, `N.m`), with `plant.base`."""


class DriveBase(Strict):
    """The drive's 1 pu: its rated speed (rad/s) and torque (N·m). With it, every mapping of a
    speed or torque in physical units is converted from the variable's unit, and an inertia
    or stiffness becomes the per-unit model's time constant."""

    speed: Annotated[float, BeforeValidator(_arithmetic), Field(gt=0, allow_inf_nan=False)]
    """The rated speed, 1 pu of speed, in rad/s."""
    torque: Annotated[float, BeforeValidator(_arithmetic), Field(gt=0, allow_inf_nan=False)]
    """The rated torque, 1 pu of torque, in N·m."""


DEFAULT_OUTPUT_LIMIT = 1000.0  # |output| on the bus beyond which an FMU has diverged (see _FmuSpec)


def _mapping(value):
    return {"source": value} if isinstance(value, str) else value


class MechanicsParameter(Strict):
    """The FMU parameter that is T1, T2 or Tc, and its unit when the FMU declares none:
    ``kg.m2`` (an inertia; also ``kg*m^2``, ``kg m2``), ``N.m/rad`` (a torsional stiffness),
    ``s`` (a time constant). Written as the bare name when the FMU declares the unit."""

    source: str
    """The FMU parameter."""
    unit: str | None = None
    """Its unit when the FMU declares none (`kg.m2`, `N.m/rad`, `s`)."""


def _parameter_field(raw, info: ValidationInfo) -> float:
    if isinstance(raw, str):
        return resolve_time_constant(raw, _T2N(info))
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise ValueError(f"expected a number or 'x T2N', got {raw!r}")
    if not math.isfinite(raw):
        raise ValueError(f"expected a finite number, got {raw!r}")
    return float(raw)


ParameterValue = Annotated[float, BeforeValidator(_parameter_field)]


def _component_parameter(raw, info: ValidationInfo):
    return raw if raw == "plant" else _parameter_field(raw, info)


# a further FMU's parameter may be "plant": the plant's time constant of that name (T1, T2, Tc;
# T2Design takes the plant's T2), from plant.mechanics, resolved when the scenario is loaded
ComponentParameter = Annotated[float | Literal["plant"], BeforeValidator(_component_parameter)]
PLANT_PARAMETERS = {"T1": "T1", "T2": "T2", "Tc": "Tc", "T2Design": "T2"}


class ParameterEvent(Strict):
    time: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    """When the parameters change (s)."""
    set: dict[str, ParameterValue] = Field(min_length=1)
    """FMU parameter -> new value (time constants may be `x T2N`)."""


CANONICAL_OUTPUTS = ("w1", "w2", "ms", "me")


class SolverSpec(Strict):
    """How a Model Exchange FMU is integrated between the communication points: fmpy's
    ``cvode`` (relative tolerance, largest step; default a fiftieth of the run) or ``euler``
    (forward Euler at a fixed ``step``)."""

    method: Literal["cvode", "euler"] = "cvode"
    """`cvode` (fmpy's CVODE) or `euler` for a Model Exchange FMU."""
    relative_tolerance: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)] = 1e-5
    """CVODE's relative tolerance."""
    max_step: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    """CVODE's largest step (s); default a fiftieth of the run."""
    step: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    """The Euler step (s), a divisor of `step`."""

    @model_validator(mode="after")
    def _euler_step(self):
        if self.method == "euler" and self.step is None:
            raise ValueError("method euler needs its fixed step (solver.step, s)")
        return self


class _FmuSpec(Strict):
    """What every FMU of a scenario has: the file, its values, its bindings to the bus.

    ``interface``: ``auto`` (Co-Simulation where the FMU has it, else Model Exchange),
    ``co-simulation`` or ``model-exchange``; ``solver`` integrates a Model Exchange FMU.
    ``limits``: the largest magnitude each output may reach on the bus (by bus name, after
    its conversion to per unit); an output that is not finite or beyond its limit stops
    the run as diverged, with the time, the variable and the value. Unlisted outputs:
    ``DEFAULT_OUTPUT_LIMIT`` (1000; a drive at a thousand times its rated speed or torque
    has broken, or its FMU's integrator has).
    """

    fmu: str
    """An FMI 2.0 or 3.0 FMU file, relative to the scenario file."""
    interface: Literal["auto", "co-simulation", "model-exchange"] = "auto"
    """`auto` (Co-Simulation where the FMU has it, else Model Exchange), `co-simulation` or `model-exchange`."""
    solver: SolverSpec = SolverSpec()
    """How a Model Exchange FMU is integrated."""
    parameters: dict[str, ParameterValue] = {}
    """Parameter values by FMU variable name (array elements `A[1,2]`)."""
    start: dict[str, Finite] = {}
    """Start values by FMU variable name."""
    inputs: dict[str, Mapping] = {}
    """FMU input <- bus name, or `{source, scale, offset, unit}`."""
    outputs: dict[str, Mapping] = {}
    """Bus name <- FMU output, or `{source, scale, offset, unit}`."""
    events: list[ParameterEvent] = []
    """`[{time, set: {PARAMETER: value}}]`: tunable parameters changed during the run."""
    limits: dict[str, PositiveFloat] = {}
    """Largest magnitude of an output on the bus, by bus name (default 1000): beyond it the run stops as diverged."""

    @field_validator("inputs", "outputs", mode="before")
    @classmethod
    def _shorthand(cls, value):
        if isinstance(value, dict):
            return {k: _mapping(v) for k, v in value.items()}
        return value


class FmuPlant(_FmuSpec):
    """The plant FMU; by default wired as the project's drive FMU.

    ``base``: the drive's 1 pu (:class:`DriveBase`). ``mechanics``: which of the FMU's
    parameters are the motor side's (``T1``), the load side's (``T2``) and the shaft's
    (``Tc``): time constants in s, or with ``base`` inertias in kg·m² and a stiffness in
    N·m/rad. The load side's is then the truth's T2, and filters may take ``T1: plant``,
    ``Tc: plant``. An entry is the parameter's name, or ``{source: NAME, unit: UNIT}`` for an
    FMU that declares no unit (:class:`MechanicsParameter`).
    """

    kind: ClassVar[str] = "fmu"
    instance_name: str = "plant"
    """The FMU instance's name (its log messages carry it)."""
    base: DriveBase | None = None
    """The drive's 1 pu `{speed: rad/s, torque: N.m}`: mapped speeds and torques are converted from their units."""
    mechanics: dict[Literal["T1", "T2", "Tc"], MechanicsParameter] = {}
    """`{T1, T2, Tc}`: the FMU parameters of motor inertia, load inertia (the true T2) and shaft, as time constants or, with `base`, inertias and a stiffness."""
    inputs: dict[str, Mapping] = Field(
        default_factory=lambda: {
            "wRef": Mapping(source="speed_reference"),
            "mL": Mapping(source="load_torque"),
        }
    )
    """FMU input <- bus name (`wRef: speed_reference`), or `{source, scale, offset, unit}`."""
    outputs: dict[str, Mapping] = Field(
        default_factory=lambda: {name: Mapping(source=name) for name in CANONICAL_OUTPUTS}
    )
    """Our signal (`w1`, `w2`, `ms`, `me`) <- FMU output, or `{source, scale, offset, unit}`."""

    @field_validator("mechanics", mode="before")
    @classmethod
    def _bare_names(cls, value):
        if isinstance(value, dict):
            return {k: _mapping(v) for k, v in value.items()}
        return value

    @field_validator("mechanics")
    @classmethod
    def _one_parameter_each(cls, value):
        # a drive has two inertias and a shaft: T2 on the motor's J1 would make the truth T1
        named: dict[str, str] = {}
        for quantity, parameter in value.items():
            if parameter.source in named:
                raise ValueError(f"{quantity} and {named[parameter.source]} both name {parameter.source!r}; "
                                 "expected a parameter of its own for each of T1, T2 and Tc")
            named[parameter.source] = quantity
        return value


class FmuComponent(_FmuSpec):
    """A further FMU on the signal bus, e.g. a controller FMU beside a vendor's plant FMU.

    ``inputs`` map FMU inputs to bus signals (signals, other FMUs' outputs, estimates
    ``NAME.T2``); ``outputs`` publish FMU outputs on the bus under the given names.
    """

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]
    """The component's name on the bus (a controller, say)."""
    parameters: dict[str, ComponentParameter] = {}
    """Parameter values; `T1: plant`, `Tc: plant` take the plant's."""

    @field_validator("parameters")
    @classmethod
    def _plant_names(cls, value):
        for name, given in value.items():
            if given == "plant" and name not in PLANT_PARAMETERS:
                raise ValueError(f"{name}: 'plant' stands for the plant's T1, T2 or Tc (parameters named T1, T2, Tc "
                                 "or T2Design)")
        return value


class RecordingPlant(Strict):
    """A recorded measurement replayed in place of the FMUs.

    ``columns`` maps roles to the recording's column names (a role left out is read from the
    column of its own name): ``time`` (s), ``me`` (the torque held over each sample), ``w1``
    (the motor speed), ``w1_measured`` (the measured motor speed, when the recording has the
    true one as well: the estimators see this one, the errors are against ``w1``), and the
    true ``w2``, ``ms``, ``mL``, ``T2`` where known. ``T2`` is the true load time constant
    when the recording has no T2 column.
    """

    kind: ClassVar[str] = "recording"
    recording: str
    """A CSV or MAT file replayed in place of an FMU, relative to the scenario file."""
    columns: dict[str, str] = {}
    """Role (`time`, `me`, `w1`, `w1_measured`, `w2`, `ms`, `mL`, `T2`) -> column name."""
    T2: TimeConstant | None = None
    """The true T2 (s or `x T2N`) where known, for the errors only."""

    @field_validator("columns")
    @classmethod
    def _known(cls, value):
        allowed = {"time", "me", "w1", "w1_measured", "w2", "ms", "mL", "T2"}
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise ValueError(f"unknown column role {unknown[0]!r}; expected some of {sorted(allowed)}")
        return value

    @field_validator("T2")
    @classmethod
    def _seconds(cls, value, info: ValidationInfo):
        return None if value is None else resolve_time_constant(value, _T2N(info))


# -- estimators --------------------------------------------------------------------


def _variance_or_auto(value):
    if isinstance(value, str) and value.strip() != "auto":
        try:
            return float(value)
        except ValueError:
            raise ValueError(f"expected a variance > 0 (pu^2) or auto, got {value!r}") from None
    return value


def _words_or_number(words: tuple[str, ...], what: str):
    """A validator for a number or one of ``words``: a word misspelt is named with the choices
    (the union's own error would only say it is no number)."""
    def check(value):
        if isinstance(value, str) and value.strip() not in words:
            try:
                return float(value)
            except ValueError:
                import difflib

                close = difflib.get_close_matches(value.strip(), words, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                choices = ", ".join([what, *map(repr, words)])
                choices = " or ".join(choices.rsplit(", ", 1))
                raise ValueError(f"expected {choices}, got {value!r}{hint}") from None
        return value
    return check


def _words_or_mapping(words: tuple[str, ...], what: str):
    """A validator for a mapping or one of ``words``: a word misspelt is named with the choices."""
    def check(value):
        if isinstance(value, str) and value.strip() not in words:
            import difflib

            close = difflib.get_close_matches(value.strip(), words, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"expected {', '.join(map(repr, words))} or {what}, got {value!r}{hint}")
        return value
    return check


class OpeningSpec(Strict):
    """The random walk of 1/T2 widened while a member is young (`estimators.opening`)."""

    factor: Annotated[float, BeforeValidator(_not_a_boolean), Field(gt=1, allow_inf_nan=False)] = \
        WalkOpening.factor
    """The walk at first, as a multiple of Q's (> 1)."""
    seconds: PositiveFloat = WalkOpening.seconds
    """How long it stays widened from when the data first inform T2, and then takes to narrow back to Q's (s)."""


class FilterSpec(Strict):
    """The filters' settings; the defaults are for identification (see :class:`estimators.FilterConfig`).

    ``R: auto`` (the default) is the variance of the noise on the estimator's ``y``: in a
    co-simulation the declared ``noise.std`` of that signal (its square), on a recording
    the variance read off the measurement (:func:`estimators.measurement_noise_variance`).
    """

    T1: PositiveFloat | Literal["plant"] = 0.203  # "plant": the plant's (plant.mechanics)
    """The motor's time constant the filters assume (s), or `plant`."""
    Tc: PositiveFloat | Literal["plant"] = 0.0026
    """The shaft's time constant the filters assume (s), or `plant`."""
    Tc_tolerance: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = SHAFT_TOLERANCE
    """How far off `Tc` may be (a fraction), identifying T2 alone: the filters run on it and on a shaft that much
    softer and stiffer, and where the data cannot tell those apart but put T2 outside its band, the run is not
    trusted (`estimators.shaft_check`); `0`: the data are not asked."""
    Q: list[Finite] | list[list[Finite]] | None = None
    """Process noise: 5 variances or a 5x5 matrix, one more for each of Tc and T1 identified (psi, then 1/T1);
    left out, the defaults of `estimators.FilterConfig` for what is identified."""
    R: Annotated[PositiveFloat | Literal["auto"], BeforeValidator(_variance_or_auto)] = "auto"
    """Variance of the speed measurement (pu²), or `auto`: from the declared noise or read off the recording."""
    P0: list[Finite] | list[list[Finite]] | None = None
    """Initial covariance: 5 variances or a 5x5 matrix, one more for each of Tc and T1 identified; left out, the
    defaults."""
    discretisation: Literal["euler", "substeps", "zoh"] = "zoh"
    """`zoh` (exact zero-order hold), `euler` (the paper's Eq. 9) or `substeps`."""
    substeps: Annotated[int, Field(ge=1, le=1000)] = 10
    """Euler sub-steps per sample with `discretisation: substeps`."""
    inv_T2_bounds: tuple[PositiveFloat, PositiveFloat] = (0.05, 50.0)
    """`[lo, hi]` (1/s): 1/T2 is kept inside after every update and prediction."""
    Tc_bounds: tuple[PositiveFloat, PositiveFloat] = (1e-4, 0.1)
    """`[lo, hi]` (s): with `identify: [T2, Tc]`, the shaft's time constant the filters may reach."""
    T1_bounds: tuple[PositiveFloat, PositiveFloat] | None = None
    """`[lo, hi]` (s): with T1 identified, the motor's time constant the filters may reach; left out, half to
    twice `T1`."""
    load: Literal["auto", "steps", "walk"] = "auto"
    """The load torque's model: `steps` (nearly constant between steps found in the innovations,
    `estimators.load_steps`), `walk` (the random walk of `Q` throughout), or `auto`: `steps` where
    Tc or T1 is identified, `walk` with T2 alone (the setting its tables were measured with)."""
    walk: Annotated[Literal["auto", "opening", "constant"] | OpeningSpec,
                    BeforeValidator(_words_or_mapping(("auto", "opening", "constant"), "the opening's settings"))] = "auto"
    """The random walk of 1/T2: `opening` (ten times Q's for a member's first 2 s of data, then back to Q's over
    2 s more, `estimators.opening`; `{factor: 10, seconds: 2}` to set them), `constant` (Q's throughout), or
    `auto`: `opening` where Tc or T1 is identified, `constant` with T2 alone (there Q's walk converges as fast)."""

    delay: Annotated[Annotated[int, Field(ge=0, le=MAX_DELAY)] | Literal["sensor", "auto"],
                     BeforeValidator(_words_or_number(("sensor", "auto"), "a whole number of samples"))] = "sensor"
    """Samples by which the measured speed lags the torque; `sensor`: what `sensors:` declares (the
    delay of the speed's sensor less the torque's); `auto`: found from the data, 0-3 samples
    (`estimators.input_search`). The filters pair each speed with the torque of its sample."""
    torque_lag: Annotated[Annotated[float, Field(ge=0, le=MAX_TORQUE_LAG, allow_inf_nan=False)] | Literal["auto"],
                          BeforeValidator(_words_or_number(("auto",), "a time constant in s"))] = 0.0
    """The current loop's time constant (s) between the torque `me` and the motor's torque, 0 none, or `auto`:
    found from the data, 0.5-8 ms; the filters take the lagged torque's mean over each sample (`estimators.inputs`)."""

    speed: Literal["sensor", "sampled", "averaged"] = "sensor"
    """How the measured speed relates to the motor's: `sampled` (its value at the sample), `averaged` (its mean
    over the sample before, an encoder's count difference), or `sensor`: `averaged` where `sensors:` declares
    an encoder on it, else `sampled`."""

    def opening(self) -> WalkOpening | str | None:
        """``FilterConfig.opening`` of ``walk``."""
        if isinstance(self.walk, OpeningSpec):
            return WalkOpening(factor=self.walk.factor, seconds=self.walk.seconds)
        return {"auto": "default", "opening": WalkOpening(), "constant": None}[self.walk]

    def candidates(self) -> tuple[tuple[int, ...] | None, tuple[float, ...] | None]:
        """The delays and the lags the data choose from (``auto``), None for a declared one."""
        return (DELAYS if self.delay == "auto" else None), (LAGS if self.torque_lag == "auto" else None)

    def config(self, Ts: float, identify=("T2",), delay: int | None = None,
               torque_lag: float | None = None, Tc: float | None = None) -> FilterConfig:
        """The estimators' :class:`~estimators.FilterConfig` (it checks Q and P0 itself);
        ``R: auto``, ``delay: sensor`` and ``speed: sensor`` have been resolved when the
        scenario was loaded (:mod:`cosim.scenario.complete`); ``delay`` and ``torque_lag``
        give one candidate's where they are ``auto``, ``Tc`` a shaft other than the given one
        (:class:`~estimators.ShaftCheck`'s copies). Q and P0 left out are the defaults for
        what is identified (``identify``)."""
        delay = self.delay if delay is None else delay
        torque_lag = self.torque_lag if torque_lag is None else torque_lag
        if ("auto" in (self.R, delay, torque_lag) or "plant" in (self.T1, self.Tc)
                or "sensor" in (delay, self.speed)):
            raise ValueError("R: auto, T1/Tc: plant, delay and speed: sensor are resolved when the scenario is "
                             "loaded, delay and torque_lag: auto by the estimator's search")
        return FilterConfig(
            T1=self.T1,
            Tc=self.Tc if Tc is None else Tc,
            Ts=Ts,
            Q=None if self.Q is None else np.array(self.Q, dtype=float),
            R=self.R,
            P0=None if self.P0 is None else np.array(self.P0, dtype=float),
            discretisation=self.discretisation,
            substeps=self.substeps,
            inv_T2_bounds=tuple(self.inv_T2_bounds),
            identify=tuple(identify),
            Tc_bounds=tuple(self.Tc_bounds),
            T1_bounds=None if self.T1_bounds is None else tuple(self.T1_bounds),
            load_steps={"auto": "default", "steps": LoadSteps(), "walk": None}[self.load],
            opening=self.opening(),
            delay=delay,
            torque_lag=torque_lag,
            speed=self.speed,
        )


class EstimatorInputs(Strict):
    u: str = "me"
    """The bus signal the estimator takes as the torque `me`."""
    y: str = "w1"
    """The bus signal the estimator takes as the measured motor speed `w1`."""


class ResetSpec(Strict):
    time: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    """When the members are reset (s): at the first sample at or after it."""
    filters: list[Annotated[int, Field(ge=1)]] = Field(min_length=1)
    """The members reset (1-based: `NEKF1` is 1)."""


def _identifiable(value: list[str]) -> list[str]:
    if "T2" not in value or len(set(value)) != len(value):
        raise ValueError(f"expected T2 with any of T1 and Tc, each once ([T2], [T2, Tc], [T1, T2] or "
                         f"[T1, T2, Tc]), got {value}")
    return value


def _yaml_switch(value):
    """YAML 1.1 reads a bare ``off`` (and ``no``) as false, ``on``/``yes`` as true."""
    return {False: "off", True: "detect"}.get(value, value) if isinstance(value, bool) else value


def _yaml_switch_hold(value):
    """As :func:`_yaml_switch`, for ``hold``/``off``."""
    return {False: "off", True: "hold"}.get(value, value) if isinstance(value, bool) else value


class _EstimatorBase(Strict):
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]
    """The estimator's name: its columns are `NAME.w1` ... `NAME.T2`."""
    filter: FilterSpec = FilterSpec()
    """The filters' settings; left out, the identification defaults."""
    inputs: EstimatorInputs = EstimatorInputs()
    """Which bus signals it reads."""
    # the native kernel when it is built (auto), required (native), or the numpy reference
    backend: Literal["auto", "native", "numpy"] = "auto"
    """`auto` (the native kernel when built), `native` or `numpy`."""
    identify: Annotated[list[Literal["T1", "T2", "Tc"]], AfterValidator(_identifiable)] = ["T2"]
    """`[T2]` (T1 and Tc known), or T2 with the shaft's `Tc`, the motor's `T1` or both (`[T1, T2, Tc]`): each
    identified too, from `filter.Tc` and `filter.T1` (its columns, its band)."""
    changes: Annotated[Literal["detect", "off"], BeforeValidator(_yaml_switch)] = "detect"
    """`detect`: a change of the load nobody announces is detected from the innovations and the
    filters are corrected at it (`estimators.changes`); `off`: only `resets` restart them (the paper's set-ups)."""

    def config(self, Ts: float, delay: int | None = None, torque_lag: float | None = None,
               Tc: float | None = None) -> FilterConfig:
        """The filters' settings with what this estimator identifies (``delay``, ``torque_lag``:
        one candidate's where the filter spec leaves them to the data, ``auto``; ``Tc``: a shaft
        other than the given one)."""
        return self.filter.config(Ts, self.identify, delay, torque_lag, Tc)

    def detection(self) -> ChangeDetection | None:
        """The change detection's settings (the defaults), or None with `changes: off`."""
        return ChangeDetection() if self.changes == "detect" else None

    @property
    def members(self) -> int:
        """How many NEKFs the estimator runs (1 for a single NEKF)."""
        return len(self.initial_T2) if isinstance(self.initial_T2, list) else 1

    def build(self, Ts: float, base: Path | None = None, checked: bool = False):
        """The estimator this spec describes, stepping every ``Ts`` seconds (files relative to ``base``):
        with ``delay: auto`` or ``torque_lag: auto`` an :class:`~estimators.InputSearch` over
        the candidates. ``checked``: as a run judges it, identifying T2 alone (``Tc`` given)
        with a ``Tc_tolerance``, a :class:`~estimators.ShaftCheck` of it (a replay or an export
        takes the estimator alone).

        Raises :class:`~estimators.EstimatorConfigError` for values only the estimators
        can judge (definiteness of Q and P0, bounds of the initial T2 ...).
        """
        if not checked or "Tc" in self.identify or self.filter.Tc_tolerance == 0:
            return self._on_shaft(Ts, None)
        return ShaftCheck(lambda Tc: self._on_shaft(Ts, Tc), self.filter.Tc, self.filter.Tc_tolerance)

    def _on_shaft(self, Ts: float, Tc: float | None):
        """The estimator on the shaft ``Tc`` (None: the given one)."""
        delays, lags = self.filter.candidates()
        if delays is None and lags is None:
            return self._make(self.config(Ts, Tc=Tc))
        return InputSearch(lambda d, q: self._make(self.config(Ts, d, q, Tc)), delays or [self.filter.delay],
                           lags or [self.filter.torque_lag], name=self.name)

    def _make(self, config: FilterConfig):
        """The estimator of this spec on the filters' settings ``config``."""
        raise NotImplementedError


def _time_constants(values, info: ValidationInfo) -> list[float]:
    if not isinstance(values, list) or not values:
        raise ValueError("expected a non-empty list of time constants (seconds or 'x T2N')")
    return [resolve_time_constant(v, _T2N(info)) for v in values]


class NekfSpec(_EstimatorBase):
    type: Literal["NEKF"]
    """`NEKF`: one extended Kalman filter."""
    initial_T2: TimeConstant
    """Its initial T2 (s or `x T2N`)."""
    initial_Tc: PositiveFloat | None = None
    """With `identify: [T2, Tc]`, its initial Tc (s); left out, `filter.Tc`."""

    @field_validator("initial_T2")
    @classmethod
    def _seconds(cls, value, info: ValidationInfo):
        return resolve_time_constant(value, _T2N(info))

    def _make(self, config: FilterConfig) -> NEKF:
        return NEKF(config, self.initial_T2, name=self.name, backend=self.backend,
                    initial_Tc=self.initial_Tc, changes=self.detection())


class _BankSpec(_EstimatorBase):
    initial_T2: list[Any] = Field(min_length=1)
    """The members' initial T2, one per member (s or `x T2N`)."""
    resets: list[ResetSpec] = []
    """`[{time, filters}]`: members reset to their initial T2 and P0 at a known change."""
    initial_Tc: list[PositiveFloat] | None = None
    """With `identify: [T2, Tc]`, the members' initial Tc (s), one per member; left out, `filter.Tc` for all."""

    @field_validator("initial_T2")
    @classmethod
    def _seconds(cls, value, info: ValidationInfo):
        return _time_constants(value, info)

    def schedule(self) -> tuple[Reset, ...]:
        return tuple(Reset(r.time, tuple(r.filters)) for r in self.resets)


class MnekfSpec(_BankSpec):
    type: Literal["MNEKF"]
    """`MNEKF`: the multi-layer filter (paper Section 4)."""
    gamma: PositiveFloat = 1e5
    """Learning coefficient of Eq. (11)."""
    beta: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 10.0
    """Forgetting coefficient of Eq. (11) (1/s)."""
    error_source: Literal["prior", "posterior"] = "posterior"
    """`posterior` (y - w1(k|k)) or `prior` (the innovation) as Eq. (11)'s error."""
    error_floor: PositiveFloat = 1e-12
    """Added to the accumulated error before it is inverted (Eq. 12)."""
    lost_members: Annotated[Literal["hold", "off"], BeforeValidator(_yaml_switch_hold)] = "hold"
    """`hold`: where T1 or Tc is identified, a member the data have left behind (far from the member whose
    innovations are likeliest, once that one converged, and 100 times less likely) gets weight 0 while it is
    (`estimators.mnekf.LostMembers`); `off`:
    Eq. (12-13) as the paper has them (its tests 1-4)."""

    def layer(self) -> SecondLayer:
        """The second layer these keys describe."""
        return SecondLayer(gamma=self.gamma, beta=self.beta, error_source=self.error_source,
                           error_floor=self.error_floor,
                           lost_members=LostMembers() if self.lost_members == "hold" else None)

    def _make(self, config: FilterConfig) -> MNEKF:
        layer = self.layer()
        return MNEKF(config, self.initial_T2, layer=layer, resets=self.schedule(),
                     name=self.name, backend=self.backend, initial_Tc=self.initial_Tc, changes=self.detection())


class MmaeSpec(_BankSpec):
    type: Literal["MMAE"]
    """`MMAE`: the multiple-model adaptive estimator (a baseline)."""
    weight_floor: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 1e-3
    """Smallest weight a member keeps."""

    def _make(self, config: FilterConfig) -> MMAE:
        return MMAE(config, self.initial_T2, weight_floor=self.weight_floor,
                    resets=self.schedule(), name=self.name, backend=self.backend, initial_Tc=self.initial_Tc,
                    changes=self.detection())


class ImmSpec(_BankSpec):
    type: Literal["IMM"]
    """`IMM`: the interacting multiple model (a baseline)."""
    transition: Annotated[float, Field(gt=0, le=1)] | list[list[Finite]] = 0.98
    """Probability per sample of switching to another member."""

    def _make(self, config: FilterConfig) -> IMM:
        return IMM(config, self.initial_T2, transition=self.transition,
                   resets=self.schedule(), name=self.name, backend=self.backend, initial_Tc=self.initial_Tc,
                   changes=self.detection())


class FmuEstimatorSpec(Strict):
    """An estimator FMU (e.g. written by ``cosim export-estimator``) in place of an
    in-process estimator: stepped once per sample with ``me`` and ``w1``, its outputs
    recorded and scored like an estimator's (``NAME``, ``NAME.NEKFi``)."""

    type: Literal["FMU"]
    """`FMU`: an estimator FMU (ours from `cosim export-estimator`, or another's)."""
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]
    """The estimator's name: its columns are `NAME.w1` ... `NAME.T2`."""
    fmu: str
    """The estimator FMU, relative to the scenario file."""
    inputs: EstimatorInputs = EstimatorInputs()
    """Which bus signals it reads."""
    parameters: dict[str, Finite] = {}
    """Its parameters by name."""
    resets: list[ResetSpec] = []
    """`[{time, filters}]`: members reset through its `NEKFi.reset` inputs."""

    @property
    def members(self) -> None:
        return None  # known once the FMU is opened

    def build(self, Ts: float, base: Path | None = None, checked: bool = False):
        """The estimator FMU (``checked`` asks nothing more of it: it publishes no likelihood)."""
        from ..fmi.estimator import FmuEstimator

        path = (base or Path(".")) / self.fmu
        return FmuEstimator(path, self.name, Ts, dict(self.parameters),
                            tuple(Reset(r.time, tuple(r.filters)) for r in self.resets))


Estimator = Annotated[Union[NekfSpec, MnekfSpec, MmaeSpec, ImmSpec, FmuEstimatorSpec], Field(discriminator="type")]


# -- the rest ----------------------------------------------------------------------


class NoiseSpec(Strict):
    """Seeded white measurement noise added to the copies of signals the estimators see.

    A recording's measurements carry their own noise: noise is added to them only with
    ``add_to_recording: true`` (an explicit choice, e.g. to study a noisier sensor).
    """

    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    """Seed of the measurement noise (runs are reproducible)."""
    # at most 10^6 (in the bus's units, per unit after plant.base): far above any sensor, and
    # its square (R: auto) stays a finite double
    std: dict[str, Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]] = {}
    """Standard deviation per signal (`w1: 0.002`), added to what the estimators see."""
    add_to_recording: bool = False
    """Also add it to a recording's own measurement (to study a noisier sensor)."""


class EncoderSpec(Strict):
    """An incremental encoder on the motor: the speed is the count difference over each sample
    (`cosim.run.sensors`)."""

    counts_per_rev: Annotated[int, Field(ge=1, le=2**31)]
    """Counts per revolution, as counted (a quadrature count of 2048 lines: 8192)."""
    speed_base_rpm: PositiveFloat
    """The motor speed of 1 pu (1/min)."""
    angle: str | None = None
    """The bus signal of the motor angle (rad) it counts, an FMU output such as the bench plant's `phi1`; left out: the speed integrated."""

    @property
    def w_base(self) -> float:
        """The motor speed of 1 pu in rad/s."""
        return 2 * math.pi * self.speed_base_rpm / 60

    def quantum(self, step: float) -> float:
        """The speed of one count per sample of ``step`` s, pu: the resolution of its speed."""
        return 2 * math.pi / (self.counts_per_rev * step * self.w_base)


class SensorSpec(Strict):
    """How the estimators' copy of a bus signal is measured (`cosim.run.sensors`): made so from
    the true signal with an FMU plant; declared only for a recording, whose measurement was made
    so already."""

    encoder: EncoderSpec | None = None
    """An incremental encoder: the mean speed over the sample, quantized by the count."""
    delay: Annotated[int, Field(ge=0, le=MAX_DELAY)] = 0
    """Samples by which the measurement lags the signal (the filters pair a late speed with the torque of its sample)."""
    noise: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 0.0
    """White noise (pu, standard deviation) on the reading, besides `noise.std`."""


class TruthSpec(Strict):
    """Where the reference values of the load torque and of T2 come from.

    ``T2`` names the plant parameter that is the true load time constant (tracked through
    events and connections), or gives its value (``2 T2N``, seconds) for an FMU that has
    no such parameter, e.g. a vendor's plant parametrised by inertias.
    """

    mL: str | None = "load_torque"
    """Where the true load torque comes from: a signal (default `load_torque`) or a recording's column."""
    T2: str | float | None = "T2"
    """Where the true T2 comes from: a plant parameter (default `T2`), a value, or null for none."""

    @field_validator("T2")
    @classmethod
    def _name_or_value(cls, value, info: ValidationInfo):
        if isinstance(value, str) and value.isidentifier():
            return value
        return None if value is None else resolve_time_constant(value, _T2N(info))


class Connection(Strict):
    """``from`` an estimator output (``NAME.T2``, ``NAME.w2`` ...) ``to`` a plant input or
    tunable parameter (``plant.NAME``); applied one step later (see the documentation)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)
    source: str = Field(alias="from")
    """`from:` an estimate (`MNEKF.T2`) or a bus signal."""
    target: str = Field(alias="to")
    """`to:` an FMU input or tunable parameter (`controller.T2Hat`)."""
    scale: Scalar = 1.0
    """Factor applied on the way."""
    offset: Scalar = 0.0
    """Added after the scale."""


class OutputsSpec(Strict):
    folder: str | None = None
    """Results folder, relative to the scenario file (default `results/<name>/`)."""
    formats: list[Literal["csv", "mat", "parquet"]] = ["csv", "mat"]
    """Time-series files: `csv`, `mat`, `parquet`."""
    figures: bool = True
    """Draw Figures 3 and 4."""
    figure_formats: list[Literal["png", "pdf"]] = Field(default=["png"], min_length=1)
    """`png`, and `pdf` too if listed."""
    chunk: Annotated[int, Field(ge=1, le=10_000_000)] = 8192
    """Rows recorded per chunk written to disk."""


def _plant_kind(value) -> str | None:
    if isinstance(value, dict):
        return "recording" if "recording" in value and "fmu" not in value else "fmu"
    return getattr(value, "kind", "fmu")  # anything else is judged as an FMU plant (and rejected there)


class Scenario(Strict):
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")]
    """The run's name (the default results folder)."""
    description: str = ""
    """One line on what the run is."""
    T2N: PositiveFloat = DEFAULT_T2N
    """Nominal load time constant (s); time constants may be written `3 T2N`."""
    # at most 1 s: the shaft's resonance of a two-mass drive lies at tens of Hz (the paper's Ts is 5 ms);
    # at least 10 us: a drive's fastest loop, the current loop, samples at 8-20 kHz (a microsecond
    # step is a unit typed wrong, and millions of samples for a few seconds)
    step: Annotated[PositiveFloat, Field(ge=1e-5, le=1.0)] = 0.005
    """The communication step Ts (s)."""
    duration: PositiveFloat | None = None  # required with an FMU plant; a recording's length if left out
    """Run length (s), a multiple of `step`; with a recording, left out: all of it."""
    plant: Annotated[
        Union[Annotated[FmuPlant, Tag(FmuPlant.kind)], Annotated[RecordingPlant, Tag(RecordingPlant.kind)]],
        Discriminator(_plant_kind),
    ]
    """The plant: an FMU (`fmu:`) or a recording (`recording:`)."""
    signals: dict[str, Signal] = {}
    """Named sources on the bus: constant, steps, table, ramp, reversal, csv, external."""
    truth: TruthSpec = TruthSpec()
    """Where the reference load torque and T2 come from."""
    noise: NoiseSpec = NoiseSpec()
    """Measurement noise added to what the estimators see."""
    sensors: dict[str, SensorSpec] = {}
    """Per bus signal the estimators see (`w1`), how it is measured: an encoder, a delay, noise."""
    components: list[FmuComponent] = []
    """Further FMUs on the bus (a controller, say)."""
    order: list[str] | None = None
    """The order the FMUs are visited each step (default: the plant, then the components)."""
    # sequential: the FMUs visited in `order`, each reading what the earlier ones wrote at t_k;
    # parallel: every FMU's outputs of t_k read first, then every input set (Jacobi, as OSP
    # libcosim and Vico ecos step)
    coupling: Literal["sequential", "parallel"] = "sequential"
    """`sequential` (each FMU reads what earlier ones wrote at t_k) or `parallel` (Jacobi, as libcosim and ecos)."""
    estimators: list[Estimator] = Field(default_factory=list)
    """The estimators, each stepped with `u(t_k)` and `y(t_k)`."""
    connections: list[Connection] = []
    """`[{from, to, scale, offset}]`: estimates fed to FMU inputs or tunable parameters."""
    outputs: OutputsSpec = OutputsSpec()
    """What the results folder gets."""

    @property
    def samples(self) -> int:
        return int(round(self.duration / self.step)) + 1


def key_descriptions(model: type[BaseModel]) -> dict[str, str]:
    """The attribute docstring of every field of ``model`` (the string literal right after
    its annotation, in its class or a base class), by field name; what the documentation's
    scenario-key reference shows."""
    import inspect
    import textwrap

    found: dict[str, str] = {}
    for cls in reversed(model.__mro__):
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)) or cls.__module__ != __name__:
            continue
        body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
        for statement, following in zip(body, body[1:]):
            if (isinstance(statement, ast.AnnAssign) and isinstance(statement.target, ast.Name)
                    and isinstance(following, ast.Expr) and isinstance(following.value, ast.Constant)
                    and isinstance(following.value.value, str)):
                found[statement.target.id] = inspect.cleandoc(following.value.value)
    return {name: found[name] for name in model.model_fields if name in found}
