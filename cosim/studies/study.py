"""Study files: a base scenario and the axes to vary, expanded into cases.

    name: extended
    base: test1.yaml                 # the base scenario, relative to the study file
    axes:                            # the cartesian product of all axes
      plant.parameters.T2: {from: 0.5, to: 6.5, count: 25, unit: T2N}
      estimators[0].initial_T2:
        - [6.5 T2N, 0.5 T2N]
        - [6.5 T2N, 3.5 T2N, 0.5 T2N]
      noise.seed: [1, 2]
    cases:                           # or an explicit list (added after the product)
      - {plant.parameters.T2: 2 T2N, noise.seed: 7}
    outputs: {timeseries: false}

Any scenario key can be an axis (the key syntax of ``cosim run --set``; ``[*]`` sets every
item of a list: ``estimators[*].filter.R``). A range is
``{from, to, count}`` (evenly spaced, both ends included) or ``{from, to, step}``;
``unit: T2N`` writes its values as multiples of T2N.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..scenario import Document, Scenario, ScenarioError, load_document, parse_key, set_value, validate
from ..scenario.locate import scenario_error


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


# The most cases one study may have: each is a row of sweep.csv and a few numbers on the
# client while the sweep runs (CaseSpace makes a case only when its turn comes).
MAX_CASES = 2_000_000


class RangeAxis(_Strict):
    start: float = Field(alias="from", allow_inf_nan=False)
    stop: float = Field(alias="to", allow_inf_nan=False)
    count: Annotated[int, Field(ge=1, le=MAX_CASES)] | None = None
    step: Annotated[float, Field(gt=0)] | None = None
    unit: Literal["T2N"] | None = None

    @model_validator(mode="after")
    def _one_of(self):
        if (self.count is None) == (self.step is None):
            raise ValueError("give either count or step")
        if self.stop < self.start:
            raise ValueError("'to' must not be below 'from'")
        if self.step is not None and (self.stop - self.start) / self.step >= MAX_CASES:
            raise ValueError(f"the step makes more than {MAX_CASES:,} values; at most {MAX_CASES:,} in one study")
        return self

    def values(self) -> list:
        if self.count is not None:
            points = np.linspace(self.start, self.stop, self.count)
        else:
            points = np.arange(self.start, self.stop + self.step * 1e-9, self.step)
        points = [float(round(p, 12)) for p in points]
        return [f"{p:g} T2N" for p in points] if self.unit == "T2N" else points


class StudyOutputs(_Strict):
    folder: str | None = None
    timeseries: bool = False
    figure_formats: list[Literal["png", "pdf"]] = Field(default=["png"], min_length=1)
    results: Literal["auto", "csv", "parquet"] = "auto"
    """The cases' rows: `csv` one `sweep.csv`, `parquet` Parquet parts under `sweep/` with an
    append-only index (needs pyarrow); `auto` Parquet above 100,000 cases where pyarrow is
    installed, and the form an existing ledger has."""


class Study(_Strict):
    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    base: str
    axes: dict[str, RangeAxis | list[Any]] = {}
    cases: list[dict[str, Any]] = []
    outputs: StudyOutputs = StudyOutputs()
    report: Literal["figure5", "claims"] | None = None

    @model_validator(mode="after")
    def _something(self):
        if not self.axes and not self.cases:
            raise ValueError("a study needs axes or cases")
        for key in list(self.axes) + [k for case in self.cases for k in case]:
            try:
                parse_key(key)
            except ValueError as exc:
                raise ValueError(f"axis {key!r}: {exc}") from None
        for key, values in self.axes.items():
            if isinstance(values, list) and not values:
                raise ValueError(f"axis {key!r} has no values")
        return self


@dataclass(frozen=True)
class Case:
    """One run of a study: the values of the axes and the scenario they make."""

    index: int
    values: dict[str, Any]
    case_id: str


def load_study(path: str | Path) -> tuple[Study, Document]:
    document = load_document(Path(path))
    try:
        study = Study.model_validate(document.data)
    except ValidationError as exc:
        raise scenario_error(document, exc.errors(include_url=False)) from None
    base = Path(document.file).resolve().parent / study.base
    if not base.exists():
        raise document.error(("base",), f"expected an existing scenario file, {base} not found")
    if base.resolve() == Path(document.file).resolve():
        raise document.error(("base",), "expected the scenario the study runs, not the study's own file")
    if _is_study(base):
        raise document.error(("base",), f"expected a scenario file, {base.name} is a study (it has a base and axes "
                                        "or cases); a study runs a scenario")
    _refuse_too_many(study, document)
    _refuse_duplicates(study, document)
    return study, document


def _is_study(path: Path) -> bool:
    try:
        data = load_document(path).data
    except ScenarioError:
        return False  # the scenario's own errors are said where it is loaded
    return isinstance(data, dict) and "base" in data and ("axes" in data or "cases" in data)


def _refuse_too_many(study: Study, document: Document) -> None:
    """The cases counted before any is made: a product of long axes would fill the memory
    before the first case runs."""
    sizes = [axis.count if isinstance(axis, RangeAxis) and axis.count else
             len(axis.values() if isinstance(axis, RangeAxis) else axis) for axis in study.axes.values()]
    total = (math.prod(sizes) if sizes else 0) + len(study.cases)
    if total > MAX_CASES:
        product = " × ".join(f"{size:,}" for size in sizes)
        raise document.error(("axes",) if sizes else ("cases",),
                             f"the study makes {total:,} cases ({product or 'cases'}"
                             f"{f' + {len(study.cases):,} cases' if sizes and study.cases else ''}); at most "
                             f"{MAX_CASES:,} in one study: coarsen an axis or split the study")


def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def _refuse_duplicates(study: Study, document: Document) -> None:
    """A value given twice on an axis, or a case given twice, would be one case counted as
    two (one row in sweep.csv for two runs announced): an error at its key. Found without
    making the product's cases: with each axis's values distinct its combinations are, and an
    explicit case repeats one of them only if it sets exactly the axes, each to one of its values."""
    axis_values = {}
    for key, axis in study.axes.items():
        seen = set()
        for value in axis.values() if isinstance(axis, RangeAxis) else list(axis):
            if _canonical(value) in seen:
                raise document.error(("axes", key), f"the value {value!r} is given twice; each value once")
            seen.add(_canonical(value))
        axis_values[key] = seen
    explicit = set()
    for i, case in enumerate(study.cases):
        in_product = bool(axis_values) and set(case) == set(axis_values) and all(
            _canonical(value) in axis_values[key] for key, value in case.items())
        if in_product or _canonical(case) in explicit:
            raise document.error(("cases", i), "this case is given twice (it is also a case of the axes, "
                                 "or an earlier item of cases); each case once")
        explicit.add(_canonical(case))


def case_id(values: dict) -> str:
    """A case's identity in the ledger: a hash of its values (the same values, the same case,
    whatever its place in the study)."""
    return hashlib.sha256(json.dumps(values, sort_keys=True, default=str).encode()).hexdigest()[:16]


class CaseSpace(Sequence):
    """The cases of a study, each made from its index when asked for: the cartesian product of
    the axes (``itertools.product``'s order, the last axis fastest), then the explicit cases.

    Nothing is held per case: a study of 10⁶ cases costs its axes' values. Case ``i`` of the
    product has on axis ``k`` the value of index ``(i // stride_k) % size_k``, ``stride_k``
    the product of the sizes of the axes after ``k``."""

    def __init__(self, study: Study):
        self.keys = list(study.axes)
        self.axis_values = [axis.values() if isinstance(axis, RangeAxis) else list(axis)
                            for axis in study.axes.values()]
        self.sizes = [len(values) for values in self.axis_values]
        self.product = math.prod(self.sizes) if self.keys else 0
        self.strides = [math.prod(self.sizes[k + 1:]) for k in range(len(self.keys))]
        self.explicit = [dict(case) for case in study.cases]

    def __len__(self) -> int:
        return self.product + len(self.explicit)

    def values(self, index: int) -> dict[str, Any]:
        if not 0 <= index < len(self):
            raise IndexError(index)
        if index >= self.product:
            return dict(self.explicit[index - self.product])
        return {key: values[(index // stride) % size] for key, values, stride, size
                in zip(self.keys, self.axis_values, self.strides, self.sizes)}

    def __getitem__(self, index: int) -> Case:
        if index < 0:
            index += len(self)
        values = self.values(index)
        return Case(index, values, case_id(values))

    def done(self, numbers: list[int], ids: list[str]) -> np.ndarray:
        """Which cases a ledger's finished rows (their case numbers and ids) stand for, as a
        mask: a row counts for the case whose id it has, at its number, or, where the
        study's values moved since (an axis reordered), wherever that id now is."""
        mask = np.zeros(len(self), dtype=bool)
        moved = []
        for number, identity in zip(numbers, ids):
            if 0 <= number < len(self) and self[number].case_id == identity:
                mask[number] = True
            else:
                moved.append(identity)
        if moved:  # every case's id, once
            wanted = set(moved)
            for index in range(len(self)):
                if self[index].case_id in wanted:
                    mask[index] = True
        return mask

    def digits(self, indices: np.ndarray, keys: list[str]) -> np.ndarray:
        """For cases of the product (``indices`` below :attr:`product`), the number made of
        their value indices on ``keys`` alone (mixed radix, in the axes' order): two cases
        share it exactly when they share their values on those axes."""
        number = np.zeros(len(indices), dtype=np.int64)
        for key, stride, size in zip(self.keys, self.strides, self.sizes):
            if key in keys:
                number = number * size + (indices // stride) % size
        return number

    def combinations(self, keys: list[str]) -> int:
        """How many distinct values :meth:`digits` takes on ``keys``."""
        return math.prod(size for key, size in zip(self.keys, self.sizes) if key in keys)

    def matching(self, keys: list[str], number: int) -> Iterator[int]:
        """The indices, in order, of the product's cases whose :meth:`digits` on ``keys`` is
        ``number``."""
        start, free = 0, []
        for key, stride, size in reversed(list(zip(self.keys, self.strides, self.sizes))):
            if key in keys:
                number, digit = divmod(number, size)
                start += digit * stride
            else:
                free.append((stride, size))
        free.reverse()
        for digits in itertools.product(*(range(size) for _, size in free)):
            yield start + sum(digit * stride for digit, (stride, _) in zip(digits, free))


def expand(study: Study) -> CaseSpace:
    return CaseSpace(study)


def case_document(base: Document, case: Case) -> Document:
    """The base scenario with the case's values set (as ``--set`` would)."""
    document = Document(data=_copy(base.data), file=base.file, lines=dict(base.lines), override_origin="the study")
    for key, value in case.values.items():
        set_value(document, key, _copy(value))
    return document


def _copy(value):
    """A deep copy of YAML data (mappings, lists, scalars): what ``copy.deepcopy`` makes,
    several times faster (a study of thousands of cases copies its base for every one)."""
    if isinstance(value, dict):
        return {key: _copy(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_copy(item) for item in value]
    if isinstance(value, (str, int, float, bool, type(None))):
        return value
    return copy.deepcopy(value)  # anything else YAML or a study may hold


def case_scenario(base: Document, case: Case) -> tuple[Scenario, Document]:
    document = case_document(base, case)
    return validate(document), document


__all__ = ["Case", "CaseSpace", "Study", "case_document", "case_id", "case_scenario", "expand", "load_study"]
