"""Property-based tests (hypothesis) of the spec parser: whatever a scenario file or a request holds, the
parser answers with a task, a limit or its own one-line error (TaskSpecError) that names the parameter; it
never raises anything else. Bad gains (NaN, infinite, negative, zero, absurd, not numbers) are refused by
every task type with the same message."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from esb_core.limits import InputLimit
from esb_core.task_specs import build_spec, scenario_specs, spec_from_json
from esb_core.tasks import Task, TaskSpecError
from esb_core.tasks.spec import MAX_GAIN, short
from esb_robots.scenario_file import load_scenario_specs

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

VALID = {  # one valid spec of each built-in type
    "position": {"frame": "ee", "target": [0.3, 0.2, 0.8], "k": 1.0},
    "coordinate": {"frame": "ee", "axis": "z", "target": 0.45, "k": 100},
    "orientation": {"frame": "ee", "axis": [0, 0, 1], "direction": [1, 0, 0]},
    "look_at": {"frame": "camera", "desired": [0, 0, 1], "source": "vision", "max_age": 0.2},
    "joint_limits": {"lower_deg": [-165, -115], "upper_deg": [165, 115], "k": 4},
    "joint_velocity_limits": {"max": [1.0, 2.0]},
}
TASK_TYPES = [t for t in VALID if t != "joint_velocity_limits"]
KEYS = sorted({key for spec in VALID.values() for key in spec} | {"gain", "lower", "upper", "angle", "max_deg_s"})

scalars = (
    st.none()
    | st.booleans()
    | st.integers()
    | st.integers(min_value=10**300, max_value=10**400)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8)
)
json_values = st.recursive(
    scalars,
    lambda children: st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=8), children, max_size=5),
    max_leaves=12,
)
spec_values = json_values | st.sampled_from([*VALID["position"].values(), [0.1, 0.2], {"type": "sine"}])


def _check_error(exc: TaskSpecError) -> None:
    text = str(exc)
    assert text and "\n" not in text and "Traceback" not in text


def _build(spec):
    try:
        built = build_spec(spec)
    except TaskSpecError as exc:
        _check_error(exc)
        return exc
    assert isinstance(built, Task | InputLimit)
    return built


@SETTINGS
@given(json_values)
def test_any_value_is_a_spec_or_a_one_line_error(value):
    _build(value)


@SETTINGS
@given(
    st.sampled_from(sorted(VALID)),
    st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=6), spec_values, max_size=6),
)
def test_any_parameters_of_a_known_type_give_an_error_at_a_parameter(type_name, params):
    spec = {**params, "name": "t", "type": type_name}
    result = _build(spec)
    if isinstance(result, TaskSpecError):
        assert result.task == "t"
        cls = type(build_spec({"name": "x", "type": type_name, **VALID[type_name]}))
        # a parameter's error names it (given, missing or unknown); an error across parameters names none
        assert result.path == () or result.path[0] in set(spec) | set(cls.parameter_names()), result


@SETTINGS
@given(st.sampled_from(sorted(VALID)), st.sampled_from(KEYS), spec_values)
def test_one_bad_parameter_in_a_valid_spec_is_reported_at_its_key(type_name, key, value):
    spec = {"name": "t", "type": type_name, **VALID[type_name], key: value}
    result = _build(spec)
    if isinstance(result, TaskSpecError) and key in VALID[type_name] and not isinstance(value, dict | list | str):
        # a number, a boolean or None where the valid spec had its value: the error is about that key
        assert result.path[:1] in ((key,), ()), result


gains = st.sampled_from(["gain", "k"])
bad_gains = (
    st.sampled_from([math.nan, math.inf, -math.inf, 0, 0.0, -0.0, True, False, None, "2", [1.0], {"k": 1}])
    | st.floats(max_value=0.0)
    | st.floats(min_value=MAX_GAIN, exclude_min=True)
    | st.integers(max_value=0)
    | st.integers(min_value=int(MAX_GAIN) + 1)
)


def _without_joint_limit_k(type_name: str) -> dict:
    """A valid spec named t; for joint limits without k, which is the other name of their gain."""
    spec = {**VALID[type_name], "name": "t", "type": type_name}
    if type_name == "joint_limits":
        del spec["k"]
    return spec


@SETTINGS
@given(st.sampled_from(TASK_TYPES), gains, bad_gains)
def test_bad_gains_are_refused_by_every_task_type_in_one_line(type_name, key, gain):
    spec = {**_without_joint_limit_k(type_name), key: gain}
    with pytest.raises(TaskSpecError) as exc:
        build_spec(spec)
    assert str(exc.value) == f"{key} (task 't'): must be a positive number of at most 1e+06, got {short(gain)}"


@SETTINGS
@given(st.sampled_from(TASK_TYPES), st.floats(min_value=0.0, max_value=MAX_GAIN, exclude_min=True))
def test_any_gain_in_range_is_taken_and_echoed(type_name, gain):
    spec = {**_without_joint_limit_k(type_name), "gain": gain}
    task = build_spec(spec)
    assert task.spec()["gain"] == gain and build_spec(task.spec()).spec() == task.spec()


@SETTINGS
@given(st.sampled_from(["NaN", "Infinity", "-Infinity", "-1", "0", "1e7", "1" + "0" * 400, "true", '"1"', "null"]))
def test_bad_gains_in_request_text_are_one_line_errors(literal):
    text = '{"name": "p3", "type": "position", "frame": "ee", "target": [0.4, 0, 0.6], "gain": ' + literal + "}"
    with pytest.raises(TaskSpecError) as exc:
        build_spec(spec_from_json(text))
    assert str(exc.value).startswith("gain (task 'p3'): must be a positive number of at most 1e+06, got ")
    _check_error(exc.value)


@SETTINGS
@given(st.text(max_size=200) | json_values.map(json.dumps))
def test_any_request_text_is_a_spec_or_a_one_line_error(text):
    try:
        spec = spec_from_json(text)
    except TaskSpecError as exc:
        _check_error(exc)
        return
    _build(spec)


@SETTINGS
@given(
    json_values
    | st.dictionaries(st.sampled_from(["tasks", "safety", "timeline"]), json_values | st.lists(json_values), max_size=3)
)
def test_any_scenario_data_gives_specs_or_an_error_at_its_entry(data):
    try:
        specs = scenario_specs(data)
    except TaskSpecError as exc:
        _check_error(exc)
        if exc.path:
            assert exc.path[0] in ("tasks", "safety") and (len(exc.path) == 1 or isinstance(exc.path[1], int))
        return
    assert all(isinstance(build_spec(spec), Task | InputLimit) for spec in specs)


finite = st.floats(min_value=-10, max_value=10, allow_nan=False)


@SETTINGS
@given(
    st.lists(finite, min_size=3, max_size=3),
    st.floats(min_value=1e-6, max_value=MAX_GAIN),
    st.sampled_from([None, "linear", "sine"]),
    st.lists(finite, min_size=3, max_size=3),
)
def test_a_valid_spec_reads_back_from_its_echo(target, k, kind, other):
    if kind == "linear":
        value: object = {"type": "linear", "start": target, "velocity": other}
    elif kind == "sine":
        value = {"type": "sine", "center": target, "amplitude": other, "frequency_hz": 0.5, "phase": 0.1}
    else:
        value = target
    task = build_spec({"name": "p", "type": "position", "frame": "ee", "target": value, "k": k})
    echo = task.spec()
    again = build_spec(json.loads(json.dumps(echo)))  # as `esb task list` sends it and a scenario file holds it
    assert again.spec() == echo
    np.testing.assert_array_equal(again.target.value(0.7), task.target.value(0.7))


yaml_like = st.text(alphabet=st.sampled_from(list("[]{}:,-'\"\n #&*!|>%@`tasksafetyname: type12.e")), max_size=120)


@SETTINGS
@given(st.sampled_from([".yaml", ".toml"]), st.text(max_size=120) | yaml_like)
def test_any_scenario_file_gives_specs_or_a_one_line_error(suffix, text):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"s{suffix}"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            load_scenario_specs(path)
        except TaskSpecError as exc:
            _check_error(exc)
            assert str(exc).startswith(str(path))
