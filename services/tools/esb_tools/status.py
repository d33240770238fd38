"""`esb status`: which services are alive, their latest ServiceStatus, and the loop's cycle statistics."""

from __future__ import annotations

from typing import Any

import zenoh

from esb_runtime import decode, topics
from esb_runtime.client import alive_services, latest_samples
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.robot_status import mode_of
from esb_runtime.service import SCHED_FIFO_COUNTER
from esb_tools.status_conflicts import conflict_lines

SAMPLE_WINDOW_S = 1.2  # ServiceStatus comes about twice a second


def decode_sample(topic: topics.Topic, sample: zenoh.Sample | None) -> Any:
    """The sample's message through the decode boundary, or None (no sample, or one that does not decode)."""
    if sample is None:
        return None
    try:
        return decode.receive(topic, sample.payload.to_bytes())
    except topics.DecodeError:
        return None


def _counters(counters) -> str:
    return " ".join(f"{k}={v:g}" for k, v in sorted(counters.items()) if k != SCHED_FIFO_COUNTER)


def scheduling(counters) -> str:
    """What the service's ServiceStatus says it runs with: "SCHED_FIFO N", "normal", or "?" (not reported)."""
    if SCHED_FIFO_COUNTER not in counters:
        return "?"
    priority = int(counters[SCHED_FIFO_COUNTER])
    return f"SCHED_FIFO {priority}" if priority > 0 else "normal"


def report(session: zenoh.Session, robot: str) -> tuple[list[str], set[str]]:
    """Lines to print and the set of services alive."""
    state_key, controller_key = topics.JOINT_STATE.key(robot), topics.CONTROLLER_STATUS.key(robot)
    robot_key = topics.ROBOT_STATUS.key(robot)
    keys = [topics.SERVICE_STATUS.key(robot), state_key, robot_key, controller_key]
    samples = latest_samples(session, keys, SAMPLE_WINDOW_S)
    alive = alive_services(session, robot)  # after the window: a new session needs a moment for routes
    statuses = {}
    for key, sample in samples.items():
        is_status = topics.topic_for_key(key) is topics.SERVICE_STATUS
        if is_status and (msg := decode_sample(topics.SERVICE_STATUS, sample)):
            statuses[msg.service or key.rsplit("/", 1)[-1]] = msg
    names = f": {', '.join(sorted(alive))}" if alive else ""
    lines = [f"robot {robot}: {len(alive)} service(s) alive{names}"]
    rows = [("SERVICE", "ALIVE", "STATE", "SCHEDULING", "MESSAGE")]
    counters = [""]
    for name in sorted(alive | set(statuses)):
        st = statuses.get(name)
        rows.append(
            (
                name,
                "yes" if name in alive else "NO",
                st.state if st else "(no status)",
                scheduling(st.counters) if st else "",
                st.message if st else "",
            )
        )
        counters.append(_counters(st.counters) if st else "")
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for row, counts in zip(rows, counters, strict=True):
        lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=False)) + "  " + row[4])
        if counts:
            lines.append(f"    {counts}")
    if state := decode_sample(topics.JOINT_STATE, samples.get(state_key)):
        robot_status = decode_sample(topics.ROBOT_STATUS, samples.get(robot_key))
        lines.append(robot_line(state, robot_status))
    if ctrl := decode_sample(topics.CONTROLLER_STATUS, samples.get(controller_key)):
        hold = f"  holding ({ctrl.hold_reason})" if ctrl.holding else ""
        lines.append(
            f"controller: {ctrl.controller or 'esb'}  stack {ctrl.stack or 'empty'!r}  solve {ctrl.solve_us:.0f} us  "
            f"qp {ctrl.qp_status or '-'} x{ctrl.qp_count}  qp_failures {ctrl.qp_failures}  "
            f"dropped {ctrl.dropped_messages}{hold}"
        )
        lines += [f"  {line}" for line in conflict_lines(ctrl)]
        if line := torque_line(ctrl):
            lines.append(f"  {line}")
    return lines, alive


def robot_line(state: pb.JointState, status: pb.RobotStatus | None) -> str:
    """The robot's line: its latest JointState, with its RobotStatus (mode, lockstep, why it holds) when one
    arrived within the window (about 2 Hz)."""
    line = f"robot: t={state.header.stamp:.3f} s  seq {state.header.seq}  "
    if status is None:
        hold = "holding" if state.holding else "running"
        return line + f"{hold}  last command seq {state.last_command_seq}  (no robot status yet)"
    mode = mode_of(status.mode)
    hold = f"holding ({status.hold_reason})" if state.holding else "running"
    return (
        line + f"{hold}  lockstep {'on' if status.lockstep else 'off'}  mode {mode.value if mode else '?'}  "
        f"last command seq {state.last_command_seq}"
        + (f"  wrong-mode commands {status.wrong_mode_commands}" if status.wrong_mode_commands else "")
    )


def torque_line(ctrl: pb.ControllerStatus) -> str:
    """Torque mode: tau per joint [Nm], the smallest margin to its bound and which bounds act; "" otherwise."""
    if ctrl.mode != pb.JOINT_MODE_TORQUE or not ctrl.torque:
        return ""
    tau = " ".join(f"{t:.1f}" for t in ctrl.torque)
    line = f"torque [Nm]: {tau}"
    if ctrl.torque_margin:
        j = min(range(len(ctrl.torque_margin)), key=lambda i: ctrl.torque_margin[i])
        line += f"  smallest margin {ctrl.torque_margin[j]:.1f} Nm (joint {j + 1})"
    active = [str(i + 1) for i, a in enumerate(ctrl.torque_bound_active) if a]
    return line + f"  bounds acting: {', '.join(active) if active else 'none'}"
