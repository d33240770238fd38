"""A scripted run written straight to an MCAP file: values chosen per cycle, no Zenoh, no clock.

synthetic_log publishes a run over Zenoh in real time, so what reaches the file depends on timing; the
tests of the `esb log` readers that assert exact figures need a file whose every value is known. Here
the test describes each 3 ms cycle (a :class:`Cycle`) and :func:`write_log` turns it into the messages
the simulator and the controller would publish (JointState, JointCommand, ControllerStatus and a
ControllerEvent at each stack change), written with the recorder's own writer (esb_recorder's McapSink),
so channels, schemas and metadata are those of a recording. Velocity and torque mode alike.

The robot's RobotStatus is written at the first cycle and at each change of its hold. ``contract="earlier"``
writes the log a recorder of the contract before the narrow one wrote instead: no RobotStatus, each JointState
with its hold_reason, lockstep, camera_frame, mode and wrong_mode_commands, each JointCommand with its string
mode and repeated velocity, position and torque, under that schema
(:func:`earlier_contract`: esb.proto's JointState with those fields put back, in a descriptor pool of its own).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message

from esb_recorder.mcap_sink import McapSink
from esb_runtime import topics
from esb_runtime.kinds import event_kind
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.robot_status import joint_mode

START_NS = 1_700_000_000_000_000_000  # wall clock of the first cycle [ns]: any fixed value
ANSWER_NS = 500_000  # a command is published this long after the state it answers [ns]: within the 3 ms deadline
EMPTY = "empty"
HOLD_REASON = "command timeout"  # the controller's name of the stack without tasks


@dataclass
class Cycle:
    """One cycle of the scripted robot and controller, at simulation time ``t`` [s].

    ``command`` is what JointCommand carries: u [rad/s] in velocity mode, tau - g(q) [Nm] in torque mode.
    ``task_h``: h of every stability task the controller holds; a task's priority in the status is its
    index in ``stack`` (-1 when not stacked). ``safety_h``: h of the safety tasks (always priority -1).
    ``torque`` (tau with gravity [Nm]) and ``torque_limit`` (u_max per joint [Nm]) only in torque mode.
    ``holding``: the robot's watchdog hold is engaged in this cycle. ``events``: (kind, detail) of further
    ControllerEvents of this cycle, e.g. ("task_added", spec JSON); stack events are written by themselves.
    """

    t: float
    stack: str
    command: Sequence[float]
    previous_stack: str = ""
    progress: float = 1.0  # transition progress, 0..1, 1 when settled
    task_h: dict[str, float] = field(default_factory=dict)
    safety_h: dict[str, float] = field(default_factory=dict)
    mode: Mode = Mode.VELOCITY
    torque: Sequence[float] = ()
    torque_limit: Sequence[float] = ()
    holding: bool = False
    events: Sequence[tuple[str, str]] = ()

    @property
    def stacked(self) -> list[str]:
        """The stack's task names, highest priority first ([] for the empty stack)."""
        return [] if self.stack == EMPTY else [n.strip() for n in self.stack.split("<")]


def joint_names(n: int) -> list[str]:
    return [f"joint_{i}" for i in range(1, n + 1)]


# the fields JointState had before the narrow contract: (name, number, type)
_EARLIER_STATE_FIELDS = (
    ("hold_reason", 8, descriptor_pb2.FieldDescriptorProto.TYPE_STRING),
    ("lockstep", 10, descriptor_pb2.FieldDescriptorProto.TYPE_BOOL),
    ("camera_frame", 13, descriptor_pb2.FieldDescriptorProto.TYPE_BOOL),
    ("mode", 14, descriptor_pb2.FieldDescriptorProto.TYPE_STRING),
    ("wrong_mode_commands", 15, descriptor_pb2.FieldDescriptorProto.TYPE_UINT64),
)
# JointCommand's before its oneof: (name, number, type, repeated)
_EARLIER_COMMAND_FIELDS = (
    ("velocity", 3, descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE, True),
    ("position", 4, descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE, True),
    ("mode", 7, descriptor_pb2.FieldDescriptorProto.TYPE_STRING, False),
    ("torque", 8, descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE, True),
)


def _as_string(file: descriptor_pb2.FileDescriptorProto, message: str, name: str, number: int) -> None:
    """The field `name` of `message` back to the string it was, under its number then."""
    m = next(m for m in file.message_type if m.name == message)
    kept = [f for f in m.field if f.name != name]
    del m.field[:], m.reserved_range[:]
    m.field.extend(kept)
    m.field.add(
        name=name,
        number=number,
        type=descriptor_pb2.FieldDescriptorProto.TYPE_STRING,
        label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
    )


def earlier_contract() -> dict[str, type[Message]]:
    """The earlier contract's message classes by name (JointState, JointCommand, ControllerStatus and ControllerEvent
    as they were; the others as today), built from esb.proto's descriptor with the removed fields put back, in a pool
    of their own (so the names do not clash)."""
    file = descriptor_pb2.FileDescriptorProto()
    pb.DESCRIPTOR.CopyToProto(file)
    state = next(m for m in file.message_type if m.name == "JointState")
    del state.reserved_range[:]
    del state.reserved_name[:]
    optional, repeated = (
        descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
        descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED,
    )
    for name, number, kind in _EARLIER_STATE_FIELDS:
        state.field.add(name=name, number=number, type=kind, label=optional)
    _as_string(file, "ControllerStatus", "mode", 46)
    _as_string(file, "ControllerEvent", "kind", 2)
    command = next(m for m in file.message_type if m.name == "JointCommand")
    kept = [f for f in command.field if not f.HasField("oneof_index")]
    del command.field[:], command.oneof_decl[:], command.reserved_range[:], command.reserved_name[:]
    command.field.extend(kept)
    for name, number, kind, is_repeated in _EARLIER_COMMAND_FIELDS:
        command.field.add(name=name, number=number, type=kind, label=repeated if is_repeated else optional)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file)
    descriptor = pool.FindFileByName(file.name)
    return {name: message_factory.GetMessageClass(d) for name, d in descriptor.message_types_by_name.items()}


def state_message(seq: int, c: Cycle, joints: list[str], earlier: dict[str, type[Message]] | None = None) -> Message:
    """The cycle's JointState; of the earlier contract (with its hold_reason, mode, ...) when `earlier` is given."""
    msg: Any = (earlier["JointState"] if earlier else pb.JointState)(
        names=joints, position=[0.0] * len(joints), velocity=[0.0] * len(joints)
    )
    msg.header.seq, msg.header.stamp = seq, c.t
    msg.holding = c.holding
    msg.command_state_seq = max(seq - 1, 0)  # the previous state's answer, applied in this cycle
    msg.command_latency_us = ANSWER_NS / 1e3 if seq > 1 else 0.0
    if earlier:
        msg.hold_reason = HOLD_REASON if c.holding else ""
        msg.lockstep, msg.camera_frame, msg.mode = True, seq % 11 == 0, c.mode.value
    return msg


def robot_status_message(seq: int, c: Cycle) -> pb.RobotStatus:
    """The robot's status at the cycle (written when its hold changes)."""
    mode = pb.JOINT_MODE_TORQUE if c.mode is Mode.TORQUE else pb.JOINT_MODE_VELOCITY
    msg = pb.RobotStatus(mode=mode, lockstep=True, holding=c.holding, camera_every=11)
    msg.hold_reason, msg.state = (HOLD_REASON, "holding") if c.holding else ("", "running")
    msg.header.seq, msg.header.stamp = seq, c.t
    return msg


def command_message(seq: int, c: Cycle, earlier: dict[str, type[Message]] | None = None) -> Message:
    """The cycle's JointCommand; of the earlier contract (a string mode beside repeated fields) when `earlier`."""
    msg: Any
    if earlier:
        msg = earlier["JointCommand"](state_seq=seq, mode=c.mode.value)
        (msg.torque if c.mode is Mode.TORQUE else msg.velocity).extend(c.command)
    else:
        msg = pb.JointCommand(state_seq=seq)
        (msg.torque.tau if c.mode is Mode.TORQUE else msg.velocity.u).extend(c.command)
    msg.header.seq, msg.header.stamp = seq, c.t
    return msg


def status_message(seq: int, c: Cycle, earlier: dict[str, type[Message]] | None = None) -> Any:
    """The controller's status as esb_controller.cycle fills it: stability tasks first, then the safety tasks;
    of the earlier contract (its mode a string) when `earlier`."""
    msg: Any = (earlier["ControllerStatus"] if earlier else pb.ControllerStatus)(
        stack=c.stack,
        previous_stack=c.previous_stack,
        transition_progress=c.progress,
        mode=c.mode.value if earlier else joint_mode(c.mode),
        state_seq=seq,
    )
    msg.header.seq, msg.header.stamp = seq, c.t
    stacked = c.stacked
    for name, h in c.task_h.items():
        msg.tasks.add(name=name, type="position", h=h, priority=stacked.index(name) if name in stacked else -1)
    for name, h in c.safety_h.items():
        msg.tasks.add(name=name, type="joint_limits", h=h, priority=-1, safety=True)
    if c.mode is Mode.TORQUE:
        msg.torque.extend(c.torque)
        msg.torque_limit.extend(c.torque_limit)
        msg.torque_margin.extend(lim - abs(tau) for tau, lim in zip(c.torque, c.torque_limit, strict=True))
        msg.torque_bound_active.extend(False for _ in c.torque)
    else:
        msg.velocity.extend(c.command)
    return msg


def write_log(
    path: Path,
    cycles: Iterable[Cycle],
    robot: str = topics.DEFAULT_ROBOT,
    model: str | None = None,
    n_joints: int | None = None,
    joints: Sequence[str] | None = None,
    contract: str = "narrow",
) -> int:
    """Write the cycles to a new MCAP file at ``path``, with the recorder's metadata (its ``robot``, and
    ``model`` when given) and end-of-recording summary; returns the number of cycles written. The joints
    are named ``joints`` if given, else joint_1..joint_n, n the length of the first command unless
    ``n_joints`` is given. contract: "narrow" (today's) or "earlier" (a log of the contract before it)."""
    earlier = earlier_contract() if contract == "earlier" else None
    sink = McapSink(path)
    start = datetime.fromtimestamp(START_NS / 1e9, UTC).isoformat()
    metadata: dict[str, object] = {"robot": robot, "software_version": "scripted", "start_time": start}
    if model is not None:
        metadata["model"] = model
    sink.add_metadata("recorder", metadata)
    keys = {t: t.key(robot) for t in (topics.JOINT_STATE, topics.JOINT_COMMAND, topics.CONTROLLER_STATUS)}
    event_key = topics.CONTROLLER_EVENT.key(robot)
    names: list[str] | None = list(joints) if joints is not None else None
    if names is None and n_joints is not None:
        names = joint_names(n_joints)
    last_stack = EMPTY
    held: bool | None = None
    seq = 0
    for c in cycles:
        seq += 1
        names = names or joint_names(len(c.command))
        wall_ns = START_NS + round(c.t * 1e9)
        state = state_message(seq, c, names, earlier)
        sink.write(
            keys[topics.JOINT_STATE],
            state.SerializeToString(),
            topics.attachment(seq, c.t, wall_ns),
            wall_ns,
            type(state) if earlier else None,
        )
        if earlier is None and c.holding != held:  # the robot's status at once on a change
            held = c.holding
            key, ns = topics.ROBOT_STATUS.key(robot), wall_ns + 1
            sink.write(key, robot_status_message(seq, c).SerializeToString(), topics.attachment(seq, c.t, ns), ns)
        for topic, msg, ns in (
            (topics.JOINT_COMMAND, command_message(seq, c, earlier), wall_ns + ANSWER_NS),
            (topics.CONTROLLER_STATUS, status_message(seq, c, earlier), wall_ns + ANSWER_NS),
        ):
            own = type(msg) if earlier else None
            sink.write(keys[topic], msg.SerializeToString(), topics.attachment(seq, c.t, ns), ns, own)
        events = [(kind, c.stack, c.stack, detail) for kind, detail in c.events]
        if c.stack != last_stack:  # the applied change, as the controller reports it
            events.append(("stack", c.stack, last_stack, ""))
            last_stack = c.stack
        for kind, stack, previous, detail in events:
            event: Any = (earlier["ControllerEvent"] if earlier else pb.ControllerEvent)(
                kind=kind if earlier else event_kind(kind), stack=stack, previous_stack=previous, detail=detail
            )
            event.header.seq, event.header.stamp = seq, c.t
            ns = wall_ns + ANSWER_NS
            own = type(event) if earlier else None
            sink.write(event_key, event.SerializeToString(), topics.attachment(seq, c.t, ns), ns, own)
    messages = sum(counts.messages for counts in sink.counts.values())
    sink.add_metadata("recording_summary", {"messages": str(messages), "dropped_messages": "0", "unknown_keys": []})
    sink.finish()
    return seq
