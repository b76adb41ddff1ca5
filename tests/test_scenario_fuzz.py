"""Fuzzing scenario files (acceptance 6): wrong types, missing and extra keys, odd YAML,
huge and negative numbers. Every file either runs or fails with a ScenarioError."""

from __future__ import annotations

import copy

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from cosim.run.estimators import build_estimators
from cosim.run import Simulation
from cosim.run.recorder import Recorder
from cosim.scenario import validate
from cosim.scenario import ScenarioError
from cosim.scenario.source import parse_yaml
from scenario_support import base_scenario

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run

BASE = base_scenario(duration=0.1)

ODD_VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.just("3 T2N"), st.just("-2 T2N"), st.just("1e400"),
    st.lists(st.integers(-5, 5), max_size=4), st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)


def paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from paths(item, prefix + (key,))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from paths(item, prefix + (i,))


ALL_PATHS = [p for p in paths(BASE) if p]


def mutate(data, path, action, value):
    target = data
    for part in path[:-1]:
        target = target[part]
    last = path[-1]
    if action == "delete":
        del target[last]
    elif action == "replace":
        target[last] = value
    elif action == "extra" and isinstance(target, dict):
        target[f"{last}_extra"] = value


@st.composite
def scenario_texts(draw):
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        candidates = [p for p in paths(data) if p]
        path = draw(st.sampled_from(candidates))
        mutate(data, path, draw(st.sampled_from(["delete", "replace", "extra"])), draw(ODD_VALUES))
    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    garble = draw(st.sampled_from(["none", "none", "tab", "truncate", "colon", "anchor"]))
    if garble == "tab":
        text = text.replace("  ", "\t", 1)
    elif garble == "truncate":
        text = text[: draw(st.integers(0, len(text)))]
    elif garble == "colon":
        text = text.replace(":", "", 1)
    elif garble == "anchor":
        text = text + "\nalias: *missing\n"
    return text


@settings(max_examples=1000, deadline=None, suppress_health_check=list(HealthCheck))
@given(text=scenario_texts())
def test_generated_scenarios_run_or_fail_with_the_scenario_error(tmp_path_factory, text):
    folder = tmp_path_factory.mktemp("fuzz")
    try:
        document = parse_yaml(text, str(folder / "fuzz.yaml"))
        scenario = validate(document)
        estimators = build_estimators(scenario, document)
        run = Simulation(scenario, document, estimators, progress=False)
    except ScenarioError as error:
        assert str(error).startswith(str(folder / "fuzz.yaml"))
        event(f"rejected: {error.key or 'document'}".split("[")[0])
        return
    try:
        if scenario.samples <= 400:
            recorder = Recorder(folder / "raw", run.layout.columns)
            stop = run.execute(recorder)
            recorder.close()
            event("ran" if stop is None else "ran, stopped early")
        else:
            event("valid (long, not run)")
    finally:
        run.close()
