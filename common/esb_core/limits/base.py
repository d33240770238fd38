"""An input limit: per-joint bounds lo <= u <= hi on the QP's input (box constraints of QPs 7, 12 and 13).

Declared like a task, in the same scenario sections and over the same `esb task add` (a spec whose type is
a registered limit type is a limit, any other a task: is_limit_spec), but the controller keeps limits apart
from its tasks (EsbController.limits) and turns them into the QP's bounds, not into rows. A limit type is
one class, its parameters typed fields: ``class JointVelocityLimit(InputLimit, type_name="joint_velocity_limits")``
with ``max: np.ndarray = param(...)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.tasks.fields import Declared
from esb_core.tasks.spec import TaskSpecError, TypeRegistry, check_name

LIMIT_TYPES: TypeRegistry[InputLimit] = TypeRegistry("limit")  # every InputLimit subclass with a type_name


class InputLimit(Declared, ABC):
    """Bounds on u, one (lo_j, hi_j) per joint; several limits together bound u by the tightest of each.
    A subclass registers under its type name (``type_name=...``), declares its parameters as fields
    (esb_core.tasks.fields) and implements bounds(). name: shares the namespace of the task names."""

    registry: ClassVar[TypeRegistry[Any]] = LIMIT_TYPES

    def __post_init__(self) -> None:
        """The name and every parameter checked (Declared)."""
        check_name(self.name)
        super().__post_init__()

    @abstractmethod
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi), per joint, in the units of u (rad/s in velocity mode)."""

    def spec(self) -> dict[str, Any]:
        """The full description: name, type and params()."""
        return {"name": self.name, "type": self.type_name, **self.params()}

    def validate(self, model: RobotModel) -> None:
        """Raise TaskSpecError if the bounds do not fit this robot (one per joint)."""
        lo, _ = self.bounds()
        if lo.size != model.nq:
            raise TaskSpecError(f"{lo.size} bounds given, the robot has {model.nq} joints", (), self.name)


def limit_from_spec(spec: Any) -> InputLimit:
    """Build an input limit; raises TaskSpecError saying what is wrong."""
    return LIMIT_TYPES.build(spec)


def is_limit_spec(spec: Any) -> bool:
    """True when spec is a mapping whose type is a registered limit type (then it is no task)."""
    return isinstance(spec, dict) and LIMIT_TYPES.get(spec.get("type")) is not None
