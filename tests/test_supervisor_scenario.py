"""Scenario files: the shipped ones load, bad ones are rejected with the file and entry named."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from esb_robots import scenario
from esb_robots.scenario import ScenarioError, StackChange, TimelineCursor

TASKS = """
tasks:
  - {name: p1, type: position, frame: ee, target: [0.3, 0.2, 0.8], k: 1.0}
  - {name: v, type: look_at, frame: camera, source: vision, desired: [0, 0, 1], k: 10}
safety:
  - {name: limits, type: joint_limits, lower_deg: [-1, -1], upper_deg: [1, 1], k: 4}
"""


def write(tmp_path: Path, body: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(body))
    return path


def test_paper_scenario_is_eq_56():
    sc = scenario.load("paper")
    assert [(c.time, c.stack) for c in sc.timeline] == [
        (0, "empty"),
        (5, "p1 < v"),
        (35, "p1 < z3 < v"),
        (65, "p1 < p2 < v"),
        (86, "p2 < p1 < v"),
    ]
    assert sc.until == 110
    tasks = {t["name"]: t for t in sc.tasks}
    assert tasks["z3"] == {"name": "z3", "type": "coordinate", "frame": "link3", "axis": "z", "target": 0.45, "k": 100}
    assert tasks["v"]["source"] == "vision"
    assert [t["type"] for t in sc.safety] == ["joint_limits"]
    assert sc.safety[0]["upper_deg"] == [165, 115, 165, 115, 165, 115, 165]


def test_short_scenario_has_the_same_stacks_and_tasks():
    paper, short = scenario.load("paper"), scenario.load("paper_short.yaml")
    assert [c.stack for c in short.timeline] == [c.stack for c in paper.timeline]
    assert short.all_tasks == paper.all_tasks
    assert short.until < paper.until


def test_toml_scenario(tmp_path):
    path = write(
        tmp_path,
        """
        until = 3
        [[tasks]]
        name = "p1"
        type = "position"
        frame = "ee"
        target = [0.3, 0.2, 0.8]
        [[timeline]]
        time = 0
        stack = "empty"
        [[timeline]]
        time = 1.5
        stack = "p1"
        """,
        "s.toml",
    )
    sc = scenario.load(path)
    assert sc.timeline == (StackChange(0.0, "empty"), StackChange(1.5, "p1"))


@pytest.mark.parametrize(
    ("timeline", "error"),
    [
        ("[{time: 0, stack: empty}, {time: 0, stack: p1}]", r"timeline\[1\]: time 0 s is not after"),
        ("[{time: 2, stack: p1}, {time: 1, stack: v}]", r"timeline\[1\]: .*ascending"),
        ("[{time: 0, stack: [p1, v]}]", r"timeline\[0\]: stack must be text"),
        ("[{time: 0, stack: p1 < p9}]", r"timeline\[0\]: unknown task 'p9'"),
        ("[{time: 0, stack: p1 < limits}]", r"timeline\[0\]: 'limits' is a safety task"),
        ("[{time: 0, stack: p1 <}]", r"timeline\[0\]: malformed stack"),
        ("[{time: -1, stack: p1}]", r"timeline\[0\].time: expected a non-negative number"),
        ("[{at: 0, stack: p1}]", r"timeline\[0\]: expected \{time: SECONDS, stack: TEXT\}"),
        ("[]", r"'timeline' must be a non-empty list"),
    ],
)
def test_bad_timeline_names_the_entry(tmp_path, timeline, error):
    path = write(tmp_path, TASKS + f"timeline: {timeline}\nuntil: 10\n")
    with pytest.raises(ScenarioError, match=error) as exc:
        scenario.load(path)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize(
    ("body", "error"),
    [
        (TASKS + "timeline: [{time: 5, stack: p1}]\nuntil: 4\n", r"until 4 s is before the last timeline entry"),
        (TASKS + "timeline: [{time: 5, stack: p1}]\n", r"'until' .* is missing"),
        (
            "tasks: [{name: p1, type: teleport}]\ntimeline: [{time: 0, stack: p1}]\nuntil: 1\n",
            r"s.yaml: tasks\[0\]\.type \(task 'p1'\): unknown type 'teleport'",
        ),
        (
            "tasks: [{name: p1, type: position, frame: ee}]\ntimeline: [{time: 0, stack: p1}]\nuntil: 1\n",
            r"s.yaml: tasks\[0\]\.target \(task 'p1'\): missing; give target",
        ),
        (
            "tasks: [{name: empty, type: position, frame: ee, target: [0, 0, 0]}]\n"
            "timeline: [{time: 0, stack: empty}]\nuntil: 1\n",
            r"'empty' is reserved",
        ),
        (TASKS + "tasks_typo: []\ntimeline: [{time: 0, stack: p1}]\nuntil: 1\n", r"unknown section\(s\) tasks_typo"),
        ("tasks: [\n", r"not valid YAML"),
        ("- just a list\n", r"expected a mapping"),
    ],
)
def test_bad_files(tmp_path, body, error):
    with pytest.raises(ScenarioError, match=error):
        scenario.load(write(tmp_path, body))


def test_duplicate_task_names(tmp_path):
    body = TASKS.replace("name: limits", "name: v") + "timeline: [{time: 0, stack: p1}]\nuntil: 1\n"
    with pytest.raises(ScenarioError, match="defined twice: v"):
        scenario.load(write(tmp_path, body))


def test_missing_file_lists_the_shipped_scenarios(tmp_path):
    with pytest.raises(ScenarioError, match=r"no such file \(shipped scenarios: .*paper_short"):
        scenario.load(tmp_path / "nope.yaml")


def test_cursor_releases_each_change_once_in_order():
    cursor = TimelineCursor(scenario.load("paper").timeline)
    assert [c.stack for c in cursor.due(0.0)] == ["empty"]
    assert cursor.due(4.99) == []
    assert [c.time for c in cursor.due(40.0)] == [5.0, 35.0]
    assert [c.time for c in cursor.due(200.0)] == [65.0, 86.0]
    assert cursor.done and cursor.due(300.0) == []
