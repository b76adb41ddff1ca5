"""The scenario schema: one YAML document describing a whole run, as pydantic models.

Top-level keys (all documented in the README's "Scenario files" section):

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

from estimators import IMM, MMAE, MNEKF, NEKF, FilterConfig, Reset, SecondLayer
from estimators.config import DEFAULT_P0, DEFAULT_Q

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
    value: Finite


def _increasing_times(points):
    times = [t for t, _ in points]
    if times != sorted(times):
        raise ValueError("the times must be in increasing order")
    return points


class StepsSignal(Strict):
    type: Literal["steps"]
    steps: Annotated[
        list[tuple[Annotated[float, Field(ge=0, allow_inf_nan=False)], Finite]],
        Field(min_length=1),
        AfterValidator(_increasing_times),
    ]
    initial: Finite = 0.0


class TableSignal(Strict):
    type: Literal["table"]
    points: Annotated[list[tuple[Finite, Finite]], Field(min_length=1), AfterValidator(_increasing_times)]


class RampSignal(Strict):
    type: Literal["ramp"]
    slope: Finite
    start: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    stop: Annotated[float, Field(gt=0)] = math.inf
    offset: Finite = 0.0


class ReversalSignal(Strict):
    type: Literal["reversal"]
    amplitude: Finite
    period: PositiveFloat
    start: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    ramp_time: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    cycles: PositiveFloat | None = None

    @model_validator(mode="after")
    def _ramp_fits(self):
        if self.ramp_time > self.period / 2:
            raise ValueError("ramp_time must not exceed half the period")
        return self


class CsvSignal(Strict):
    type: Literal["csv"]
    file: str
    time_column: str = "time"
    value_column: str
    interpolation: Literal["linear", "previous"] = "linear"


class ExternalSignal(Strict):
    """A signal the host sets when the scenario runs as a system FMU (``cosim export-system``);
    ``cosim run`` holds it at ``start``."""

    type: Literal["external"]
    start: Finite = 0.0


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
    scale: Scalar = 1.0
    offset: Scalar = 0.0
    unit: str | None = None  # the FMU variable's unit when its FMU declares none (rad/s, rpm, N.m)


class DriveBase(Strict):
    """The drive's 1 pu: its rated speed (rad/s) and torque (N·m). With it, every mapping of a
    speed or torque in physical units is converted from the variable's unit, and an inertia
    or stiffness becomes the per-unit model's time constant."""

    speed: Annotated[float, BeforeValidator(_arithmetic), Field(gt=0, allow_inf_nan=False)]
    torque: Annotated[float, BeforeValidator(_arithmetic), Field(gt=0, allow_inf_nan=False)]


DEFAULT_OUTPUT_LIMIT = 1000.0  # |output| on the bus beyond which an FMU has diverged (see _FmuSpec)


def _mapping(value):
    return {"source": value} if isinstance(value, str) else value


class MechanicsParameter(Strict):
    """The FMU parameter that is T1, T2 or Tc, and its unit when the FMU declares none:
    ``kg.m2`` (an inertia; also ``kg*m^2``, ``kg m2``), ``N.m/rad`` (a torsional stiffness),
    ``s`` (a time constant). Written as the bare name when the FMU declares the unit."""

    source: str
    unit: str | None = None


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
    set: dict[str, ParameterValue] = Field(min_length=1)


CANONICAL_OUTPUTS = ("w1", "w2", "ms", "me")


class SolverSpec(Strict):
    """How a Model Exchange FMU is integrated between the communication points: fmpy's
    ``cvode`` (relative tolerance, largest step; default a fiftieth of the run) or ``euler``
    (forward Euler at a fixed ``step``)."""

    method: Literal["cvode", "euler"] = "cvode"
    relative_tolerance: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)] = 1e-5
    max_step: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    step: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None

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
    interface: Literal["auto", "co-simulation", "model-exchange"] = "auto"
    solver: SolverSpec = SolverSpec()
    parameters: dict[str, ParameterValue] = {}
    start: dict[str, Finite] = {}
    inputs: dict[str, Mapping] = {}
    outputs: dict[str, Mapping] = {}
    events: list[ParameterEvent] = []
    limits: dict[str, PositiveFloat] = {}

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
    base: DriveBase | None = None
    mechanics: dict[Literal["T1", "T2", "Tc"], MechanicsParameter] = {}
    inputs: dict[str, Mapping] = Field(
        default_factory=lambda: {
            "wRef": Mapping(source="speed_reference"),
            "mL": Mapping(source="load_torque"),
        }
    )
    outputs: dict[str, Mapping] = Field(
        default_factory=lambda: {name: Mapping(source=name) for name in CANONICAL_OUTPUTS}
    )

    @field_validator("mechanics", mode="before")
    @classmethod
    def _bare_names(cls, value):
        if isinstance(value, dict):
            return {k: _mapping(v) for k, v in value.items()}
        return value


class FmuComponent(_FmuSpec):
    """A further FMU on the signal bus, e.g. a controller FMU beside a vendor's plant FMU.

    ``inputs`` map FMU inputs to bus signals (signals, other FMUs' outputs, estimates
    ``NAME.T2``); ``outputs`` publish FMU outputs on the bus under the given names.
    """

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]
    parameters: dict[str, ComponentParameter] = {}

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
    columns: dict[str, str] = {}
    T2: TimeConstant | None = None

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


class FilterSpec(Strict):
    """The filters' settings; the defaults are for identification (see :class:`estimators.FilterConfig`).

    ``R: auto`` (the default) is the variance of the noise on the estimator's ``y``: in a
    co-simulation the declared ``noise.std`` of that signal (its square), on a recording
    the variance read off the measurement (:func:`estimators.measurement_noise_variance`).
    """

    T1: PositiveFloat | Literal["plant"] = 0.203  # "plant": the plant's (plant.mechanics)
    Tc: PositiveFloat | Literal["plant"] = 0.0026
    Q: list[Finite] | list[list[Finite]] = list(DEFAULT_Q)
    R: Annotated[PositiveFloat | Literal["auto"], BeforeValidator(_variance_or_auto)] = "auto"
    P0: list[Finite] | list[list[Finite]] = list(DEFAULT_P0)
    discretisation: Literal["euler", "substeps", "zoh"] = "zoh"
    substeps: Annotated[int, Field(ge=1, le=1000)] = 10
    inv_T2_bounds: tuple[PositiveFloat, PositiveFloat] = (0.05, 50.0)

    def config(self, Ts: float) -> FilterConfig:
        """The estimators' :class:`~estimators.FilterConfig` (it checks Q and P0 itself);
        ``R: auto`` has been resolved when the scenario was loaded (:mod:`cosim.scenario.complete`)."""
        if "auto" in (self.R,) or "plant" in (self.T1, self.Tc):
            raise ValueError("R: auto and T1/Tc: plant are resolved when the scenario is loaded")
        return FilterConfig(
            T1=self.T1,
            Tc=self.Tc,
            Ts=Ts,
            Q=np.array(self.Q, dtype=float),
            R=self.R,
            P0=np.array(self.P0, dtype=float),
            discretisation=self.discretisation,
            substeps=self.substeps,
            inv_T2_bounds=tuple(self.inv_T2_bounds),
        )


class EstimatorInputs(Strict):
    u: str = "me"
    y: str = "w1"


class ResetSpec(Strict):
    time: Annotated[float, Field(ge=0, allow_inf_nan=False)]
    filters: list[Annotated[int, Field(ge=1)]] = Field(min_length=1)


class _EstimatorBase(Strict):
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]
    filter: FilterSpec = FilterSpec()
    inputs: EstimatorInputs = EstimatorInputs()
    # the native kernel when it is built (auto), required (native), or the numpy reference
    backend: Literal["auto", "native", "numpy"] = "auto"

    @property
    def members(self) -> int:
        """How many NEKFs the estimator runs (1 for a single NEKF)."""
        return len(self.initial_T2) if isinstance(self.initial_T2, list) else 1

    def build(self, Ts: float, base: Path | None = None):
        """The estimator this spec describes, stepping every ``Ts`` seconds (files relative to ``base``).

        Raises :class:`~estimators.EstimatorConfigError` for values only the estimators
        can judge (definiteness of Q and P0, bounds of the initial T2 ...).
        """
        raise NotImplementedError


def _time_constants(values, info: ValidationInfo) -> list[float]:
    if not isinstance(values, list) or not values:
        raise ValueError("expected a non-empty list of time constants (seconds or 'x T2N')")
    return [resolve_time_constant(v, _T2N(info)) for v in values]


class NekfSpec(_EstimatorBase):
    type: Literal["NEKF"]
    initial_T2: TimeConstant

    @field_validator("initial_T2")
    @classmethod
    def _seconds(cls, value, info: ValidationInfo):
        return resolve_time_constant(value, _T2N(info))

    def build(self, Ts: float, base: Path | None = None) -> NEKF:
        return NEKF(self.filter.config(Ts), self.initial_T2, name=self.name, backend=self.backend)


class _BankSpec(_EstimatorBase):
    initial_T2: list[Any] = Field(min_length=1)
    resets: list[ResetSpec] = []

    @field_validator("initial_T2")
    @classmethod
    def _seconds(cls, value, info: ValidationInfo):
        return _time_constants(value, info)

    def schedule(self) -> tuple[Reset, ...]:
        return tuple(Reset(r.time, tuple(r.filters)) for r in self.resets)


class MnekfSpec(_BankSpec):
    type: Literal["MNEKF"]
    gamma: PositiveFloat = 1e5
    beta: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 10.0
    error_source: Literal["prior", "posterior"] = "posterior"
    error_floor: PositiveFloat = 1e-12

    def build(self, Ts: float, base: Path | None = None) -> MNEKF:
        layer = SecondLayer(gamma=self.gamma, beta=self.beta, error_source=self.error_source,
                            error_floor=self.error_floor)
        return MNEKF(self.filter.config(Ts), self.initial_T2, layer=layer, resets=self.schedule(),
                     name=self.name, backend=self.backend)


class MmaeSpec(_BankSpec):
    type: Literal["MMAE"]
    weight_floor: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 1e-3

    def build(self, Ts: float, base: Path | None = None) -> MMAE:
        return MMAE(self.filter.config(Ts), self.initial_T2, weight_floor=self.weight_floor,
                    resets=self.schedule(), name=self.name, backend=self.backend)


class ImmSpec(_BankSpec):
    type: Literal["IMM"]
    transition: Annotated[float, Field(gt=0, le=1)] | list[list[Finite]] = 0.98

    def build(self, Ts: float, base: Path | None = None) -> IMM:
        return IMM(self.filter.config(Ts), self.initial_T2, transition=self.transition,
                   resets=self.schedule(), name=self.name, backend=self.backend)


class FmuEstimatorSpec(Strict):
    """An estimator FMU (e.g. written by ``cosim export-estimator``) in place of an
    in-process estimator: stepped once per sample with ``me`` and ``w1``, its outputs
    recorded and scored like an estimator's (``NAME``, ``NAME.NEKFi``)."""

    type: Literal["FMU"]
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]
    fmu: str
    inputs: EstimatorInputs = EstimatorInputs()
    parameters: dict[str, Finite] = {}
    resets: list[ResetSpec] = []

    @property
    def members(self) -> None:
        return None  # known once the FMU is opened

    def build(self, Ts: float, base: Path | None = None):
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
    # at most 10^6 (in the bus's units, per unit after plant.base): far above any sensor, and
    # its square (R: auto) stays a finite double
    std: dict[str, Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)]] = {}
    add_to_recording: bool = False


class TruthSpec(Strict):
    """Where the reference values of the load torque and of T2 come from.

    ``T2`` names the plant parameter that is the true load time constant (tracked through
    events and connections), or gives its value (``2 T2N``, seconds) for an FMU that has
    no such parameter, e.g. a vendor's plant parametrised by inertias.
    """

    mL: str | None = "load_torque"
    T2: str | float | None = "T2"

    @field_validator("T2")
    @classmethod
    def _name_or_value(cls, value, info: ValidationInfo):
        if isinstance(value, str) and value.isidentifier():
            return value
        return None if value is None else resolve_time_constant(value, _T2N(info))


class Connection(Strict):
    """``from`` an estimator output (``NAME.T2``, ``NAME.w2`` ...) ``to`` a plant input or
    tunable parameter (``plant.NAME``); applied one step later (see the README)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)
    source: str = Field(alias="from")
    target: str = Field(alias="to")
    scale: Scalar = 1.0
    offset: Scalar = 0.0


class OutputsSpec(Strict):
    folder: str | None = None
    formats: list[Literal["csv", "mat", "parquet"]] = ["csv", "mat"]
    figures: bool = True
    figure_formats: list[Literal["png", "pdf"]] = Field(default=["png"], min_length=1)
    chunk: Annotated[int, Field(ge=1, le=10_000_000)] = 8192


def _plant_kind(value) -> str | None:
    if isinstance(value, dict):
        return "recording" if "recording" in value and "fmu" not in value else "fmu"
    return getattr(value, "kind", "fmu")  # anything else is judged as an FMU plant (and rejected there)


class Scenario(Strict):
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    T2N: PositiveFloat = DEFAULT_T2N
    # at most 1 s: the shaft's resonance of a two-mass drive lies at tens of Hz (the paper's Ts is 5 ms)
    step: Annotated[PositiveFloat, Field(le=1.0)] = 0.005
    duration: PositiveFloat | None = None  # required with an FMU plant; a recording's length if left out
    plant: Annotated[
        Union[Annotated[FmuPlant, Tag(FmuPlant.kind)], Annotated[RecordingPlant, Tag(RecordingPlant.kind)]],
        Discriminator(_plant_kind),
    ]
    signals: dict[str, Signal] = {}
    truth: TruthSpec = TruthSpec()
    noise: NoiseSpec = NoiseSpec()
    components: list[FmuComponent] = []
    order: list[str] | None = None
    # sequential: the FMUs visited in `order`, each reading what the earlier ones wrote at t_k;
    # parallel: every FMU's outputs of t_k read first, then every input set (Jacobi, as OSP
    # libcosim and Vico ecos step)
    coupling: Literal["sequential", "parallel"] = "sequential"
    estimators: list[Estimator] = Field(default_factory=list)
    connections: list[Connection] = []
    outputs: OutputsSpec = OutputsSpec()

    @property
    def samples(self) -> int:
        return int(round(self.duration / self.step)) + 1
