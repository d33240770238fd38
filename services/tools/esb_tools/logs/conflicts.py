"""When each task conflict of a run started and ended, from ControllerStatus.yielding (esb_controller.conflicts).

A conflict is one task yielding (its slack delta above the controller's conflict_tol) under one stack, without a
break longer than MERGE_GAP_S; times are simulation times (header.stamp). The tasks above it in the stack are
named with their Table I relation to it, as last recorded during the conflict.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from esb_tools.logs.contract import word
from esb_tools.logs.read import LogFile

CONTROLLER_STATUS = "esb.ControllerStatus"
MERGE_GAP_S = 0.05  # [s of sim time]: a task that stops yielding for less than this is one conflict, not two


@dataclass
class Conflict:
    """Task `task` yielding under `stack` from `start` to `end` [s, sim time] (end None: until the log ends)."""

    task: str
    stack: str
    start: float
    end: float | None
    last_seen: float  # the last cycle it yielded
    max_delta: float
    above: list[str] = field(default_factory=list)  # the higher-priority tasks, "p1 (dependent)", as last recorded

    @property
    def duration(self) -> float | None:
        return None if self.end is None else self.end - self.start


def conflicts(log: LogFile) -> list[Conflict]:
    """The conflicts of a log, in order of start."""
    topics = [c.topic for c in log.channels if log.schema_name(c) == CONTROLLER_STATUS]
    found: list[Conflict] = []
    running: dict[tuple[str, str], Conflict] = {}
    last_t = None
    for m in log.messages(topics) if topics else ():
        msg = m.decoded
        if msg is None or not hasattr(msg, "yielding"):  # a log from before the conflict fields
            continue
        t = msg.header.stamp
        last_t = t
        delta = {task.name: task.delta for task in msg.tasks}
        now = {(name, msg.stack) for name in msg.yielding}
        for key in now:
            conflict = running.get(key)
            if conflict is None:
                conflict = Conflict(key[0], key[1], t, None, t, 0.0, _above(msg, key[0]))
                running[key] = conflict
                found.append(conflict)
            conflict.last_seen = t
            if msg.relations:  # the latest relations: a conflict often turns dependent as it settles
                conflict.above = _above(msg, key[0])
            conflict.max_delta = max(conflict.max_delta, delta.get(key[0], 0.0))
        for key, conflict in list(running.items()):
            if key not in now and t - conflict.last_seen > MERGE_GAP_S:
                conflict.end = conflict.last_seen
                del running[key]
    for conflict in running.values():  # still yielding at the end, unless it just stopped
        if last_t is not None and last_t - conflict.last_seen > 0:
            conflict.end = conflict.last_seen
    return found


def _above(msg, name: str) -> list[str]:
    stack = [s.strip() for s in msg.stack.split("<")]
    higher = stack[: stack.index(name)] if name in stack else []
    relation = {(r.first, r.second): word(r, "relation") for r in msg.relations}
    return [f"{h} ({relation[(h, name)]})" if (h, name) in relation else h for h in higher]


def format_conflicts(found: list[Conflict]) -> list[str]:
    """Lines for `esb log info`."""
    if not found:
        return ["conflicts (tasks yielding, sim time): none"]
    lines = ["conflicts (tasks yielding, sim time):"]
    for c in found:
        until = "the end" if c.end is None else f"{c.end:8.3f} s ({c.end - c.start:.3f} s)"
        with_ = f" to {', '.join(c.above)}" if c.above else " to the safety rows or input bounds"
        lines.append(f"  {c.start:8.3f} s - {until}: {c.task} yields{with_} in {c.stack}, max δ {c.max_delta:.3g}")
    return lines
