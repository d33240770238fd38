"""Stack segments of a log, in simulation time, with what each segment's tasks and commands did.

A segment is a maximal run of ControllerStatus messages with the same active (target) stack, in log
order; a stack transition (Prop. 7) therefore lies at the start of the segment it leads into. Times
are the messages' header.stamp (simulation time [s]). A segment runs from its first status to the
first status of the next segment (the last one to its last status), and the joint commands whose
header.stamp falls in that interval are its commands (simulation time is taken not to go back: one
simulator run).

Safety tasks are the status.tasks entries marked `safety`. Logs from before that flag mark none: there they
are the entries with priority -1 that are not stability tasks (the controller lists every stability task it
holds with priority -1 when it is not stacked), a stability task being recognised by having been stacked (a
priority >= 0, or its name in a status's stack or previous stack) or added or removed by a request (a
ControllerEvent task_added / task_removed) somewhere in the log. Safety tasks cannot be stacked.
"""

from __future__ import annotations

import bisect
import itertools
import json
import math
from dataclasses import dataclass, field

import numpy as np

from esb_runtime.modes import Mode
from esb_tools.logs.contract import command_values, word
from esb_tools.logs.read import LogFile, LoggedMessage

JOINT_STATE = "esb.JointState"
JOINT_COMMAND = "esb.JointCommand"
CONTROLLER_STATUS = "esb.ControllerStatus"
CONTROLLER_EVENT = "esb.ControllerEvent"
EMPTY_STACK = "empty"


def stack_tasks(stack: str) -> list[str]:
    """The task names of a stack's text ("p1 < z3 < v"), highest priority first; [] for "empty" or ""."""
    if stack.strip() in ("", EMPTY_STACK):
        return []
    return [name.strip() for name in stack.split("<")]


def mode_of(value: str) -> str:
    """A message's mode field as a mode name: logs from before torque mode carry "", which was velocity."""
    return value or Mode.VELOCITY.value


@dataclass(frozen=True)
class StatusRow:
    """What the segments need of one ControllerStatus."""

    stamp: float  # simulation time [s]
    stack: str
    previous_stack: str
    mode: str  # "velocity" or "torque"
    stacked_h: dict[str, float]  # h of the tasks with priority >= 0, by name
    unstacked_h: dict[str, float]  # h of the entries with priority -1 (safety tasks, tasks not stacked)
    torque: tuple[float, ...]  # tau [Nm], gravity included (torque mode)
    torque_margin: tuple[float, ...]  # u_max - |tau| per joint [Nm] (torque mode)
    clearance: dict[str, float] = field(default_factory=dict)  # each collision task's closest distance [m]


@dataclass(frozen=True)
class CommandRow:
    """One JointCommand: the command it carries in its mode."""

    stamp: float  # simulation time [s] of the state it answers
    values: tuple[float, ...]  # u [rad/s] (velocity mode) or tau - g(q) [Nm] (torque mode)


@dataclass
class StackSegment:
    """One stack segment; None where the log has no data for a figure."""

    stack: str
    top_task: str | None  # the stack's first (highest-priority) task, None for the empty stack
    mode: str
    start: float  # simulation time [s] of its first status
    end: float  # simulation time [s] of the next segment's first status (of its own last one for the last)
    statuses: int
    commands: int
    h_end: dict[str, float]  # each stacked task's h at the segment's last status
    min_safety_h: float | None  # smallest h of a safety task over the segment
    command_max_abs: list[float] | None  # per joint, max |command| over the segment [rad/s or Nm]
    max_command_step: float | None  # largest max_i |c_i(k) - c_i(k-1)| between consecutive commands in it
    torque_max_abs: list[float] | None  # per joint, max |tau| of the statuses [Nm] (torque mode)
    min_torque_margin: float | None  # smallest u_max - |tau| over joints and statuses [Nm] (torque mode)
    min_distance: dict[str, float] = field(default_factory=dict)  # per collision task, its smallest distance [m]


@dataclass
class SegmentInputs:
    """The messages of a log the segments are computed from, collected one message at a time."""

    statuses: list[StatusRow] = field(default_factory=list)
    commands: list[CommandRow] = field(default_factory=list)
    requested_tasks: set[str] = field(default_factory=set)  # added or removed by a request
    flagged_safety: set[str] = field(default_factory=set)  # entries marked TaskStatus.safety
    joints: list[str] = field(default_factory=list)  # JointState.names of the first state

    def add(self, m: LoggedMessage) -> None:
        """Take what the segments need from one logged message (others are ignored)."""
        msg = m.decoded
        if msg is None:
            return
        if m.schema == CONTROLLER_STATUS:
            self.statuses.append(
                StatusRow(
                    msg.header.stamp,
                    msg.stack,
                    msg.previous_stack,
                    mode_of(word(msg, "mode")),
                    {t.name: t.h for t in msg.tasks if t.priority >= 0},
                    {t.name: t.h for t in msg.tasks if t.priority < 0},
                    tuple(msg.torque),
                    tuple(msg.torque_margin),
                    {c.task: c.distance for c in msg.clearances},
                )
            )
            self.flagged_safety.update(t.name for t in msg.tasks if t.safety)
        elif m.schema == JOINT_COMMAND:
            self.commands.append(CommandRow(msg.header.stamp, command_values(msg)[1]))
        elif m.schema == CONTROLLER_EVENT and word(msg, "kind") in ("task_added", "task_removed"):
            self.requested_tasks.add(_event_task_name(word(msg, "kind"), msg.detail))
        elif m.schema == JOINT_STATE and not self.joints:
            self.joints = list(msg.names)

    def safety_tasks(self) -> list[str]:
        """Names of the status.tasks entries that are safety tasks (see the module's docstring), sorted."""
        if self.flagged_safety:
            return sorted(self.flagged_safety)
        stability = set(self.requested_tasks)
        for s in self.statuses:
            stability.update(s.stacked_h, stack_tasks(s.stack), stack_tasks(s.previous_stack))
        return sorted({name for s in self.statuses for name in s.unstacked_h} - stability)


def _event_task_name(kind: str, detail: str) -> str:
    """The task a task_added (detail: its spec as JSON) or task_removed (detail: its name) event is about."""
    if kind == "task_removed":
        return detail.strip()
    try:
        spec = json.loads(detail)
    except ValueError:
        return ""
    return str(spec.get("name", "")) if isinstance(spec, dict) else ""


def _matrix(rows: list[tuple[float, ...]]) -> np.ndarray:
    """Rows of varying length as a NaN-padded (rows, widest) matrix."""
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        out[i, : len(row)] = row
    return out


def _max_abs(rows: list[tuple[float, ...]]) -> list[float] | None:
    """Per column, the largest |value| over the rows ignoring NaN (NaN for a column of NaN); None without data."""
    m = np.abs(_matrix([r for r in rows if r]))
    if not m.size:
        return None
    finite = ~np.isnan(m)
    return [float(np.max(col[ok])) if ok.any() else math.nan for col, ok in zip(m.T, finite.T, strict=True)]


def _max_step(rows: list[tuple[float, ...]]) -> float | None:
    """Largest max_i |c_i(k) - c_i(k-1)| over consecutive rows of the same length (NaN entries ignored);
    None without such a pair."""
    steps: list[float] = []
    for a, b in itertools.pairwise(rows):
        if a and len(a) == len(b):
            d = np.abs(np.subtract(b, a))
            if not np.isnan(d).all():
                steps.append(float(np.nanmax(d)))
    return max(steps, default=None)


def _nanmin(values: list[float]) -> float | None:
    finite = [v for v in values if not math.isnan(v)]
    return min(finite) if finite else None


def _segment(rows: list[StatusRow], end: float, commands: list[CommandRow], safety: list[str]) -> StackSegment:
    first, last = rows[0], rows[-1]
    tasks = stack_tasks(first.stack)
    values = [c.values for c in commands]
    torque_mode = any(r.mode == Mode.TORQUE.value for r in rows)
    return StackSegment(
        stack=first.stack,
        top_task=tasks[0] if tasks else None,
        mode=first.mode,
        start=first.stamp,
        end=end,
        statuses=len(rows),
        commands=len(commands),
        h_end={name: last.stacked_h[name] for name in tasks if name in last.stacked_h},
        min_safety_h=_nanmin([r.unstacked_h[n] for r in rows for n in safety if n in r.unstacked_h]),
        command_max_abs=_max_abs(values),
        max_command_step=_max_step(values),
        torque_max_abs=_max_abs([r.torque for r in rows]) if torque_mode else None,
        min_torque_margin=_nanmin([m for r in rows for m in r.torque_margin]) if torque_mode else None,
        min_distance=_min_per_key([r.clearance for r in rows]),
    )


def _min_per_key(rows: list[dict[str, float]]) -> dict[str, float]:
    """Per key, the smallest value over the rows that have it (NaN ignored)."""
    out: dict[str, float] = {}
    for row in rows:
        for key, value in row.items():
            if not math.isnan(value) and value < out.get(key, math.inf):
                out[key] = value
    return out


def stack_segments(inputs: SegmentInputs) -> list[StackSegment]:
    """The stack segments of the collected statuses, in log order, each with its commands' figures."""
    runs: list[list[StatusRow]] = []
    for s in inputs.statuses:
        if runs and runs[-1][0].stack == s.stack:
            runs[-1].append(s)
        else:
            runs.append([s])
    if not runs:
        return []
    # A command goes to the last segment starting at or before its stamp; none before the first status or
    # after the last one.
    starts = [run[0].stamp for run in runs]
    ends = [*starts[1:], runs[-1][-1].stamp]
    per_segment: list[list[CommandRow]] = [[] for _ in runs]
    for c in sorted(inputs.commands, key=lambda c: c.stamp):
        i = bisect.bisect_right(starts, c.stamp) - 1
        if i >= 0 and c.stamp <= ends[-1]:
            per_segment[i].append(c)
    safety = inputs.safety_tasks()
    return [_segment(run, end, cmds, safety) for run, end, cmds in zip(runs, ends, per_segment, strict=True)]


def read_segments(log: LogFile) -> tuple[SegmentInputs, list[StackSegment]]:
    """One pass over the log's joint states, commands, statuses and events: the inputs and the segments."""
    wanted = {JOINT_STATE, JOINT_COMMAND, CONTROLLER_STATUS, CONTROLLER_EVENT}
    inputs = SegmentInputs()
    for m in log.messages([c.topic for c in log.channels if log.schema_name(c) in wanted]):
        inputs.add(m)
    return inputs, stack_segments(inputs)
