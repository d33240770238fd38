"""Task and limit specs as the controller and the tools read them: one from a request's JSON text, those of a
scenario's sections, and one built and added to a controller.

A scenario (esb_robots.scenario_file reads the file) holds ``tasks`` and ``safety`` lists of specs; the other
sections (timeline, until) are the supervisor's business. An input limit (type joint_velocity_limits, or any
registered limit type) goes in the safety list like a hard task. Errors name the entry and the parameter:
``tasks[2].gain (task 'p1'): must be a positive number of at most 1e+06, got -1``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from esb_core.limits import InputLimit, is_limit_spec, limit_from_spec
from esb_core.tasks import Measured, Task, TaskSpecError, task_from_spec
from esb_core.tasks.spec import check_spec_text

if TYPE_CHECKING:  # only a type here: the controller (OSQP, scipy) is not needed to read a scenario's tasks
    from esb_core.controller import EsbController

SECTIONS = ("safety", "tasks")  # the scenario sections that hold specs: hard tasks and limits, stability tasks


def build_spec(spec: Any) -> Task | InputLimit:
    """The input limit (its type a registered limit type) or else the task a spec describes: the one place
    that tells them apart. TaskSpecError says what is wrong."""
    return limit_from_spec(spec) if is_limit_spec(spec) else task_from_spec(spec)


def add_from_spec(controller: EsbController, spec: Any, max_ages: Mapping[str, float]) -> dict[str, Any]:
    """Build what spec describes (build_spec) and add it to the controller. A Measured task that names no
    max_age gets max_ages[its measurement] [s]. Returns the added spec; TaskSpecError says what is wrong."""
    built = build_spec(spec)
    if isinstance(built, InputLimit):
        controller.add_limit(built)
        return built.spec()
    if isinstance(built, Measured) and built.measurement is not None and built.max_age is None:
        built.max_age = max_ages.get(built.measurement)
    controller.add_task(built)
    return built.spec()


def spec_from_json(text: str) -> dict[str, Any]:
    """A spec from a request's JSON text, its size and nesting checked before it is parsed (check_spec_text)."""
    check_spec_text(text)
    try:
        spec = json.loads(text)
    except ValueError as exc:  # JSONDecodeError, and an integer of more digits than Python converts
        where = f" ({exc.msg} at char {exc.pos})" if isinstance(exc, json.JSONDecodeError) else f" ({exc})"
        raise TaskSpecError(
            f"the task description is not valid JSON{where}; "
            'send e.g. {"name": "p3", "type": "position", "frame": "ee", '
            '"target": [0.3, 0, 0.6]}'
        ) from None
    if not isinstance(spec, dict):
        raise TaskSpecError(f"a task description must be a JSON object, got {type(spec).__name__}")
    return spec


def scenario_specs(data: Any, sections: tuple[str, ...] = SECTIONS) -> list[dict[str, Any]]:
    """The specs of these sections of a scenario (its parsed file), in that order (default: safety, then the
    stability tasks), each checked (build_spec); TaskSpecError says which entry is wrong and why."""
    if not isinstance(data, Mapping):
        raise TaskSpecError(f"expected a mapping with 'tasks' and/or 'safety' lists, got {type(data).__name__}")
    specs: list[dict[str, Any]] = []
    for section in sections:
        entries = data.get(section) or []
        if not isinstance(entries, list):
            raise TaskSpecError("must be a list of task descriptions", (section,))
        for i, spec in enumerate(entries):
            try:
                build_spec(spec)
            except TaskSpecError as exc:
                raise exc.at(section, i) from None
            specs.append(dict(spec))
    return specs
