"""Reading a scenario: the YAML with its lines, the ``--set`` overrides, the schema, the checks."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from .checks import check_semantics
from .complete import complete
from .locate import scenario_error
from .schema import DEFAULT_T2N, Scenario
from .source import Document, ScenarioError, apply_override, load_document


def validate(document: Document) -> Scenario:
    """The :class:`Scenario` of a document, or the :class:`ScenarioError` of its first problem.

    ``T2N`` is read first: load time constants may be written as multiples of it.
    """
    raw_T2N = document.data.get("T2N", DEFAULT_T2N)
    T2N = raw_T2N if isinstance(raw_T2N, (int, float)) and not isinstance(raw_T2N, bool) and raw_T2N > 0 else DEFAULT_T2N
    try:
        scenario = Scenario.model_validate(document.data, context={"T2N": float(T2N)})
    except ValidationError as exc:
        raise scenario_error(document, exc.errors(include_url=False)) from None
    except (TypeError, OverflowError, RecursionError) as exc:
        raise ScenarioError(document.file, None, None, f"cannot be validated: {exc}") from None
    scenario = complete(scenario, document)
    check_semantics(scenario, document)
    return scenario


def load_scenario(path: str | Path, overrides: list[str] = ()) -> tuple[Scenario, Document]:
    """Read, override (``--set``) and validate a scenario file."""
    document = load_document(Path(path))
    for assignment in overrides:
        apply_override(document, assignment)
    return validate(document), document
