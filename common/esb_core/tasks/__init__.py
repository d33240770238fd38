"""ESB task types, one module per type; each registers itself under its type name (task_from_spec builds any)
and declares its parameters as typed fields (param, esb_core.tasks.fields)."""

from esb_core.tasks.base import (
    TAG,
    TASK_TYPES,
    Measured,
    Task,
    TaskKind,
    TaskSpecError,
    TaskValue,
    scalar,
    tasks_measuring,
)
from esb_core.tasks.distance import DistanceTask
from esb_core.tasks.fields import param
from esb_core.tasks.joint_limits import JointLimitTask
from esb_core.tasks.look_at import LookAtTask
from esb_core.tasks.orientation import OrientationTask
from esb_core.tasks.position import CoordinateTask, PositionTask
from esb_core.tasks.registry import load_task_modules, task_from_spec, task_type
from esb_core.tasks.self_collision import SelfCollisionTask
from esb_core.tasks.trajectory import Trajectory, trajectory_from_spec

__all__ = [
    "TAG",
    "TASK_TYPES",
    "CoordinateTask",
    "DistanceTask",
    "JointLimitTask",
    "LookAtTask",
    "Measured",
    "OrientationTask",
    "PositionTask",
    "SelfCollisionTask",
    "Task",
    "TaskKind",
    "TaskSpecError",
    "TaskValue",
    "Trajectory",
    "load_task_modules",
    "param",
    "scalar",
    "task_from_spec",
    "task_type",
    "tasks_measuring",
    "trajectory_from_spec",
]
