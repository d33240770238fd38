"""Task and limit types declare their parameters as typed fields (esb_core.tasks.fields): reading a spec,
defaults, the checks, errors with the parameter's path and the `params` echo all come from them; and the
spec parsing the controller and the tools share (esb_core.task_specs, esb_robots.scenario_file)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from esb_core.limits import JointVelocityLimit
from esb_core.models import PlanarArm
from esb_core.task_specs import build_spec, scenario_specs
from esb_core.tasks import (
    JointLimitTask,
    PositionTask,
    Task,
    TaskSpecError,
    TaskValue,
    load_task_modules,
    task_from_spec,
)
from esb_core.tasks.base import scalar
from esb_core.tasks.fields import param, spec_fields
from esb_core.tasks.trajectory import Trajectory
from esb_robots.scenario_file import load_scenario_specs

ROOT = Path(__file__).resolve().parents[1]


class _Reach(Task, type_name="test_reach"):
    """A type of every field kind, defined here and nowhere in the package (h is not the point)."""

    joint: int = param(doc="a joint, 0-based", minimum=0)
    target: Trajectory = param(doc="[m]", size=2)
    frame: str = param(default="ee", doc="a frame", choices=("ee", "link2"))
    weights: np.ndarray = param(default=[1.0, 1.0], doc="per axis", positive=True, size=2)
    offset: float = param(default=0.0, doc="[rad]", also={"offset_deg": np.deg2rad})
    note: float | None = param(default=None, doc="optional")
    mirrored: bool = param(default=False, doc="a switch")

    def evaluate(self, model, t) -> TaskValue:
        return scalar(0.0, np.zeros(model.nq))


def test_a_type_reads_its_fields_fills_defaults_and_echoes_them():
    task = task_from_spec({"name": "r", "type": "test_reach", "joint": 2, "target": [0.1, 0.2], "offset_deg": 90})
    assert isinstance(task, _Reach) and task.joint == 2 and task.frame == "ee"
    assert isinstance(task.target, Trajectory) and task.weights.tolist() == [1.0, 1.0]
    assert task.offset == pytest.approx(np.pi / 2) and task.note is None
    assert task.spec() == {
        "name": "r",
        "type": "test_reach",
        "joint": 2,
        "target": [0.1, 0.2],
        "frame": "ee",
        "weights": [1.0, 1.0],
        "offset": pytest.approx(np.pi / 2),
        "mirrored": False,
        "gain": 1.0,
    }  # the optional note, not given, is left out
    assert task_from_spec(task.spec()).spec() == task.spec()
    names = ["gain", "joint", "target", "frame", "weights", "offset", "note", "mirrored"]
    assert [f.name for f in spec_fields(_Reach)] == names


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"target": [0, 0]}, "joint (task 'r'): missing; give joint (a joint, 0-based)"),
        ({"joint": 1.0, "target": [0, 0]}, "joint (task 'r'): must be an integer, got 1.0"),
        ({"joint": True, "target": [0, 0]}, "joint (task 'r'): must be an integer, got True"),
        ({"joint": -1, "target": [0, 0]}, "joint (task 'r'): must be at least 0, got -1"),
        ({"joint": 0, "target": [0, 0, 0]}, "target (task 'r'): must have 2 entries, got 3"),
        (
            {"joint": 0, "target": {"type": "linear", "start": [0, 0], "velocity": [0, "fast"]}},
            "target.velocity (task 'r'): must be a list of numbers, got [0, 'fast']",
        ),
        ({"joint": 0, "target": [0, 0], "frame": "hand"}, "frame (task 'r'): must be one of ee, link2, got 'hand'"),
        (
            {"joint": 0, "target": [0, 0], "weights": [1, 0]},
            "weights (task 'r'): every entry must be a positive number of at most 1e+06, got [1.0, 0.0]",
        ),
        ({"joint": 0, "target": [0, 0], "offset": 1, "offset_deg": 1}, "offset_deg (task 'r'): give offset or"),
        ({"joint": 0, "target": [0, 0], "offset_deg": "1"}, "offset_deg (task 'r'): must be a number, got '1'"),
        ({"joint": 0, "target": [0, 0], "gain": -1}, "gain (task 'r'): must be a positive number of at most 1e+06"),
        ({"joint": 0, "target": [0, 0], "kk": 1}, "kk (task 'r'): unknown parameter(s) kk of a test_reach task"),
        ({"joint": 0, "target": [0, 0], "mirrored": 1}, "mirrored (task 'r'): must be true or false, got 1"),
    ],
)
def test_errors_name_the_parameter_and_the_task_in_one_line(params, message):
    with pytest.raises(TaskSpecError) as exc:
        task_from_spec({"name": "r", "type": "test_reach", **params})
    assert str(exc.value).startswith(message) and "\n" not in str(exc.value)


def test_a_key_from_the_spec_is_quoted_in_the_path_so_the_error_stays_one_line():
    with pytest.raises(TaskSpecError) as exc:
        task_from_spec({"name": "r", "type": "test_reach", "joint": 0, "target": [0, 0], "a\nb": 1})
    assert str(exc.value).startswith("['a\\nb'] (task 'r'): unknown parameter(s) a b of a test_reach task")
    assert TaskSpecError("x", ("tasks", 2, "target", "center")).at("s").path == ("s", "tasks", 2, "target", "center")
    assert str(TaskSpecError("x", ("tasks", 2, "target", "center"))) == "tasks[2].target.center: x"


def test_an_unknown_parameter_error_lists_what_the_type_takes():
    takes = "gain, joint, target, frame, weights, offset, offset_deg, note, mirrored"
    with pytest.raises(TaskSpecError, match=rf"it takes {takes}$"):
        task_from_spec({"name": "r", "type": "test_reach", "joint": 0, "target": [0, 0], "kk": 1})


def test_constructing_in_python_runs_the_same_checks():
    with pytest.raises(TaskSpecError, match=r"^k \(task 'p'\): must be a positive number"):
        PositionTask("p", frame="ee", target=Trajectory(np.zeros(2), np.zeros(2), np.zeros(2)), k=-1.0)
    task = PositionTask("p", 2.0, frame="ee", target=[0.5, 0.5])  # a list, converted as from a spec
    assert isinstance(task.target, Trajectory) and task.gain == 2.0
    with pytest.raises(TaskSpecError, match=r"^task 'l': lower and upper must have equal length"):
        JointLimitTask("l", lower=np.zeros(2), upper=np.ones(3))
    with pytest.raises(TaskSpecError, match=r"may use only letters"):
        JointVelocityLimit("a b", max=np.ones(2))


def test_tasks_stay_hashable_and_compare_by_identity():
    a, b = (task_from_spec({"name": "p", "type": "position", "frame": "ee", "target": [0, 1]}) for _ in range(2))
    assert a != b and len({a, b}) == 2


def test_a_type_with_a_from_spec_of_its_own_still_works():
    class Legacy(Task, type_name="test_legacy"):
        def __init__(self, name, k=1.0, gain=1.0):
            super().__init__(name, gain)
            self.k = k

        @classmethod
        def from_spec(cls, name, params):
            return cls(name, params.pop("k", 1.0), params.pop("gain", 1.0))

        def evaluate(self, model, t):
            return scalar(0.0, np.zeros(model.nq))

        def params(self):
            return {"k": self.k}

    task = task_from_spec({"name": "t", "type": "test_legacy", "k": 3})
    assert task.spec() == {"name": "t", "type": "test_legacy", "k": 3, "gain": 1.0}
    with pytest.raises(TaskSpecError, match=r"^gain \(task 't'\): must be a positive"):
        task_from_spec({"name": "t", "type": "test_legacy", "gain": 0})
    with pytest.raises(TaskSpecError, match=r"^kk \(task 't'\): unknown parameter\(s\) kk of a test_legacy task$"):
        task_from_spec({"name": "t", "type": "test_legacy", "kk": 0})


def test_a_field_of_a_type_no_spec_can_hold_is_refused_with_its_name():
    class Odd(Task, type_name="test_odd"):
        when: list[int] = param(default=None)

        def evaluate(self, model, t):
            return scalar(0.0, np.zeros(model.nq))

    with pytest.raises(TypeError, match=r"Odd.when: a parameter's type must be one of float, .* or `X \| None`"):
        spec_fields(Odd)
    with pytest.raises(TaskSpecError, match=r"^task 'o': test_odd: Odd.when: a parameter's type must be"):
        task_from_spec({"name": "o", "type": "test_odd"})  # what a spec's author sees


def test_every_built_in_type_echoes_what_reads_back_the_same():
    specs = [
        {"name": "p", "type": "position", "frame": "ee", "target": [0.5, 0.5], "k": 2},
        {"name": "z", "type": "coordinate", "frame": "ee", "axis": "y", "target": 0.3},
        {"name": "o", "type": "orientation", "frame": "ee", "angle_deg": 30},
        {"name": "v", "type": "look_at", "frame": "ee", "desired": [2, 0], "source": "vision", "max_age": 0.1},
        {"name": "l", "type": "joint_limits", "lower_deg": [-90] * 3, "upper_deg": [90] * 3, "k": 4},
        {"name": "s", "type": "joint_velocity_limits", "max_deg_s": [90] * 3},
    ]
    for spec in specs:
        built = build_spec(spec)
        again = build_spec(built.spec())
        assert again.spec() == built.spec(), spec
        built.validate(PlanarArm())
    echo = {s["name"]: build_spec(s).spec() for s in specs}
    assert echo["o"]["angle"] == pytest.approx(np.pi / 6) and "angle_deg" not in echo["o"]
    assert echo["v"]["desired"] == [1.0, 0.0] and echo["v"]["source"] == "vision"
    assert echo["l"]["gain"] == 4.0 and "k" not in echo["l"]
    assert echo["s"]["max"] == pytest.approx([np.pi / 2] * 3)


# --- the spec parsing the controller and the tools share ------------------------------------------------
P = {"name": "p1", "type": "position", "frame": "ee", "target": [0.3, 0.2, 0.8]}


def test_scenario_errors_name_the_entry_and_the_parameter():
    data = {"tasks": [P, {**P, "name": "p2"}, {**P, "name": "p3", "gain": -1}]}
    with pytest.raises(TaskSpecError) as exc:
        scenario_specs(data)
    assert str(exc.value) == "tasks[2].gain (task 'p3'): must be a positive number of at most 1e+06, got -1"
    assert exc.value.path == ("tasks", 2, "gain") and exc.value.task == "p3"
    with pytest.raises(TaskSpecError, match=r"^safety: must be a list of task descriptions$"):
        scenario_specs({"safety": {"limits": P}})
    with pytest.raises(TaskSpecError, match=r"^tasks\[0\]: a task description must be a mapping, got str$"):
        scenario_specs({"tasks": ["p1"]})
    assert scenario_specs({"tasks": [P], "safety": None, "timeline": "not read here"}) == [P]


def test_the_controller_reads_a_toml_scenario_as_the_supervisor_does(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        textwrap.dedent(
            """
            until = 3
            [[tasks]]
            name = "p1"
            type = "position"
            frame = "ee"
            target = [0.3, 0.2, 0.8]
            [[safety]]
            name = "slow"
            type = "joint_velocity_limits"
            max = [1, 1, 1]
            """
        )
    )
    assert load_scenario_specs(path) == [{"name": "slow", "type": "joint_velocity_limits", "max": [1, 1, 1]}, P]
    assert load_scenario_specs(path, ("tasks",)) == [P]


def test_a_bad_scenario_file_is_one_line_naming_the_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("tasks:\n  - {name: p1, type: position, frame: ee, target: [0, 0, 1], k: .nan}\n")
    with pytest.raises(TaskSpecError, match=rf"^{path}: tasks\[0\]\.k \(task 'p1'\): must be a positive number"):
        load_scenario_specs(path)
    path.write_text("tasks: [\n")
    with pytest.raises(TaskSpecError, match=rf"^{path}: not valid YAML: "):
        load_scenario_specs(path)
    path.write_text("tasks: " + "[" * 1500 + "]" * 1500)
    with pytest.raises(TaskSpecError, match=rf"^{path}: nested 1500 levels deep \(\[ and \{{\), more than the 32 a"):
        load_scenario_specs(path)
    path.write_text("".join(" " * i + "a:\n" for i in range(600)))  # nested by indentation
    with pytest.raises(TaskSpecError, match=rf"^{path}: nested too deeply to be read as YAML$"):
        load_scenario_specs(path)
    toml = tmp_path / "s.toml"
    toml.write_text("tasks = " + "[" * 1500 + "]" * 1500)
    with pytest.raises(TaskSpecError, match=rf"^{toml}: nested 1500 levels deep"):
        load_scenario_specs(toml)
    with pytest.raises(TaskSpecError, match=r"no/such\.yaml: cannot read: No such file"):
        load_scenario_specs(tmp_path / "no" / "such.yaml")
    assert len(load_scenario_specs("paper_short")) == 5  # a shipped scenario by its name


def test_no_service_reads_specs_with_code_of_its_own():
    """The supervisor and the controller import the shared parsing; the old module is gone."""
    assert not (ROOT / "services/controller/esb_controller/task_specs.py").exists()
    for path in (ROOT / "services").rglob("*.py"):
        assert "esb_controller.task_specs" not in path.read_text(), path


def test_the_documented_example_type_works_as_documented(tmp_path, monkeypatch):
    """docs/tasks.md's posture task as a module of one's own, under another type name (the plugin test
    defines "posture"), loaded the way ESB_TASK_MODULES loads one."""
    text = (ROOT / "docs/tasks.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0].replace('type_name="posture"', 'type_name="doc_posture"')
    (tmp_path / "doc_my_tasks.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert load_task_modules("doc_my_tasks") == ["doc_my_tasks"]
    spec = {"name": "w2", "type": "doc_posture", "joint": 2, "target": -0.4}
    task = task_from_spec(spec)
    assert task.spec() == {**spec, "k": 1.0, "gain": 1.0}
    arm = PlanarArm()
    arm.update(np.array([0.0, 0.0, 0.6]))
    task.validate(arm)
    value = task.evaluate(arm, 0.0)
    assert value.h[0] == pytest.approx(-0.5) and value.dh_dq[0].tolist() == [0.0, 0.0, pytest.approx(-1.0)]
    with pytest.raises(TaskSpecError, match=r"^joint \(task 'w2'\): the robot has 3 joints$"):
        task_from_spec({**spec, "joint": 3}).validate(arm)
    with pytest.raises(TaskSpecError, match=r"^target \(task 'w2'\): missing; give target \(q_d \[rad\]\)$"):
        task_from_spec({"name": "w2", "type": "doc_posture", "joint": 3})
