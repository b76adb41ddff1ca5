"""Where each constant of the estimators and of the trust checks comes from.

Every threshold, window and hold is a :class:`Constant` in its module's ``CONSTANTS`` table,
and the module takes its value from there, so the table is what runs. ``basis`` says what
kind of evidence stands behind the value:

- ``derived``: follows from the model or the statistics (a bound, a quantile, a unit);
- ``measured``: read off data and not chosen (a figure reported beside the value);
- ``checked``: chosen on some runs and confirmed on held-out ones (other seeds or drives);
- ``tuned``: chosen on runs that were not held out; what it was chosen on is named.

The documentation's estimator page shows every table (:func:`markdown`).
"""

from __future__ import annotations

from dataclasses import dataclass

BASES = ("derived", "measured", "checked", "tuned")


@dataclass(frozen=True)
class Constant:
    """One constant: its ``name`` (the setting or module constant it is), ``value``, ``unit``
    (``"1"`` for none), ``basis`` (one of :data:`BASES`) and ``source``, the sentence that
    completes "derived from / measured on / checked on / tuned on"."""

    name: str
    value: float
    unit: str
    basis: str
    source: str

    def __post_init__(self):
        if self.basis not in BASES:
            raise ValueError(f"{self.name}: basis {self.basis!r}, expected one of {BASES}")


class Constants(dict):
    """A module's table: ``name -> Constant``, in the order given."""

    def __init__(self, *constants: Constant):
        super().__init__((c.name, c) for c in constants)

    def value(self, name: str):
        return self[name].value


def markdown(constants: Constants) -> str:
    """The table as Markdown: name, value, unit, and where the value comes from."""
    lines = ["| constant | value | unit | basis |", "|---|---|---|---|"]
    for c in constants.values():
        lines.append(f"| `{c.name}` | {c.value:g} | {c.unit} | {c.basis}: {c.source} |")
    return "\n".join(lines)
