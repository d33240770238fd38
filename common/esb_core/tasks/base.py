"""An ESB task: a CBF h(x, t) with its gradients and a linear class-K gain gamma(h) = gain * h.

Stability tasks (one row each) are relaxed by their slack delta_i and take part in the priority stack;
safety tasks (any number of rows) are hard constraints, never relaxed. Kinematic constraint row:
dh/dq u + dh/dt + gain h >= -delta (paper eq. 7 with f = 0, g = I).

A task type is one class in one module: it registers itself under its type name when it is defined
(``class PositionTask(Task, type_name="position")``) and declares its parameters as typed fields, from which
its spec is read (``from_spec``) and written back (``params``): esb_core.tasks.fields. A task that needs a
measurement (Measured) names it, and whoever holds the measurement (the controller service) feeds it to
every task that named it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum
from typing import Any, ClassVar

import numpy as np

from esb_core.models.base import RobotModel
from esb_core.tasks.fields import Declared, param
from esb_core.tasks.spec import (  # noqa: F401  (vector_param and the errors: the tasks' shared vocabulary)
    TaskSpecError,
    TypeRegistry,
    number_param,
    positive_param,
    string_param,
    vector_param,
)

TAG = "tag"  # measurement: the vision service's tag detection, the tag's position in the camera frame [m]
DEFAULT_MAX_AGE = 0.2  # [s] oldest usable measurement of a Measured task that was given no max_age


class TaskKind(Enum):
    """STABILITY: one relaxed row, stacked by priority; SAFETY: hard rows, always enforced."""

    STABILITY = "stability"
    SAFETY = "safety"


@dataclass
class TaskValue:
    """A task's CBF at one (q, t): h (m,), dh/dq (m, nq) and the partial dh/dt (m,)."""

    h: np.ndarray  # (m,)
    dh_dq: np.ndarray  # (m, nq)
    dh_dt: np.ndarray  # (m,)


TASK_TYPES: TypeRegistry[Task] = TypeRegistry("task")  # every Task subclass defined with a type_name


class Task(Declared, ABC):
    """A CBF task h(q, t) >= 0 to be made forward invariant (safety) or driven to 0 (stability, eq. 7).

    A subclass registers under a type name, ``class PostureTask(Task, type_name="posture")``, declares its
    parameters as fields (esb_core.tasks.fields: reading the spec, defaults, checks and params come from
    them) and implements evaluate. name: as in stacks; gain: the linear class-K gain gamma [1/s]."""

    registry: ClassVar[TypeRegistry[Any]] = TASK_TYPES
    kind: ClassVar[TaskKind] = TaskKind.STABILITY
    joint_limit_margins: ClassVar[bool] = False  # h are the joints' limit margins [h1+, h1-, ...] [rad]

    gain: float = param(default=1.0, doc="the class-K gain gamma [1/s]", positive=True, kw_only=False)

    def __post_init__(self) -> None:
        """The name and every parameter checked (Declared)."""
        if not self.name or not isinstance(self.name, str):
            raise TaskSpecError("a task needs a non-empty string name")
        super().__post_init__()

    @abstractmethod
    def evaluate(self, model: RobotModel, t: float) -> TaskValue:
        """h, dh/dq, dh/dt at the model's current q and time t."""

    def spec(self) -> dict[str, Any]:
        """The full description: name, type, params() and gain (what `esb task list` shows)."""
        params = self.params()
        params.pop("gain", None)
        return {"name": self.name, "type": self.type_name, **params, "gain": self.gain}

    def drift(self, model: RobotModel, qd: np.ndarray, t: float) -> float | np.ndarray | None:
        """d/dt of hdot at zero joint acceleration, at the model's q (torque mode, eq. 48); None: not
        available analytically, torque mode differentiates numerically."""
        return None

    def available(self, t: float) -> bool:
        """False while the task should be suspended (e.g. a measured target that is missing or stale)."""
        return True

    def can_evaluate(self) -> bool:
        """True when evaluate() works, even on old data (needed while a suspended task is blended out)."""
        return True

    def validate(self, model: RobotModel) -> None:
        """Raise TaskSpecError if the task does not fit this robot (unknown frame, wrong dimension)."""


class Measured(ABC):
    """A task whose target comes from a measurement: it names the measurement (``measurement``, e.g. TAG)
    and takes each one in set_measurement. ``measurement`` may be None for an instance that needs none
    (a look-at with a geometric target). ``max_age`` [s of sim time]: the oldest measurement it uses; None
    until the feeder sets its own default (the controller service: --vision-max-age), DEFAULT_MAX_AGE
    meanwhile."""

    measurement: str | None = None
    max_age: float | None = None

    @abstractmethod
    def set_measurement(self, value: np.ndarray | None, t: float, model: RobotModel | None = None) -> None:
        """A measurement taken at sim time t, or None when there is none (the target is not visible). model:
        the robot model at the joint positions when it was taken (None: unknown), to hold it in the world."""


def tasks_measuring(tasks: Iterable[Task], measurement: str) -> list[Measured]:
    """The tasks that take this measurement (Measured tasks that named it)."""
    return [t for t in tasks if isinstance(t, Measured) and t.measurement == measurement]


def scalar(h: float, dh_dq: np.ndarray, dh_dt: float = 0.0) -> TaskValue:
    """A one-row TaskValue."""
    return TaskValue(np.array([h]), np.asarray(dh_dq, float)[None, :], np.array([dh_dt]))
