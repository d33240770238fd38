"""A synthetic run: realistic esb.* messages and camera frames at the nominal rates.

Used by the recorder tests and bench/recorder.py to exercise the recorder before (and without)
the real simulator and controller. The "controller" switches the stack from ``p1 < v`` to
``p1 < z3 < v`` halfway with a 0.5 s transition, and the "simulator" holds for a few cycles once.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import zenoh
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.session import declare_publisher

JOINTS = [f"iiwa_joint_{i}" for i in range(1, 8)]
PERIOD_S = 0.003
IMAGE_PERIOD_S = 1 / 30
STATUS_PERIOD_S = 0.5
UNKNOWN_KEY_SUFFIX = "debug/raw"  # a key topics does not know: recorded as raw bytes


@dataclass
class SyntheticRun:
    duration_s: float = 3.0
    robot: str = topics.DEFAULT_ROBOT
    image_width: int = 320
    image_height: int = 240
    images: bool = True
    unknown_every: int = 100  # one raw sample on an unknown key every N cycles (0: none)
    reliable: bool = False  # block instead of drop on congestion: tests compare exact counts

    def _publisher(self, session: zenoh.Session, topic: topics.Topic, key: str) -> zenoh.Publisher:
        if self.reliable:
            return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        return declare_publisher(session, topic, key)

    def state(self, seq: int, t: float, holding: bool) -> pb.JointState:
        q = [0.3 * math.sin(0.5 * t + j) for j in range(7)]
        msg = pb.JointState(
            names=JOINTS,
            position=q,
            velocity=[0.15 * math.cos(0.5 * t + j) for j in range(7)],
            effort=[1.0 + j for j in range(7)],
            position_desired=[x + 1e-3 for x in q],
            holding=holding,
            last_command_seq=max(seq - 1, 0),
            command_state_seq=max(seq - 1, 0),  # the answer to the previous state, applied in this cycle
            command_latency_us=500.0 if seq > 1 else 0.0,
        )
        msg.header.seq, msg.header.stamp = seq, t
        return msg

    def command(self, seq: int, t: float) -> pb.JointCommand:
        u = [0.15 * math.cos(0.5 * t + j) for j in range(7)]
        q_d = [0.3 * math.sin(0.5 * t + j) + 1e-3 for j in range(7)]
        msg = pb.JointCommand(state_seq=seq, velocity=pb.VelocityCommand(u=u, q_d=q_d))
        msg.header.seq, msg.header.stamp = seq, t
        return msg

    def stack_at(self, t: float) -> tuple[str, str, float]:
        """(stack, previous stack, transition progress) of the scripted controller."""
        switch = self.duration_s / 2
        if t < switch:
            return "p1 < v", "empty", 1.0
        return "p1 < z3 < v", "p1 < v", min((t - switch) / 0.5, 1.0)

    def status(self, seq: int, t: float) -> pb.ControllerStatus:
        stack, previous, progress = self.stack_at(t)
        names = stack.split(" < ")
        tasks = [
            pb.TaskStatus(
                name=n,
                type="position" if n != "v" else "vision",
                h=-math.exp(-t) * (i + 1),
                delta=0.01 * i * (1 + math.sin(t)),
                priority=i,
            )
            for i, n in enumerate(names)
        ]
        msg = pb.ControllerStatus(
            stack=stack,
            previous_stack=previous,
            transition_progress=progress,
            tasks=tasks,
            v=[0.001 * k * math.sin(t) for k in range(len(names) * (len(names) - 1) // 2)],
            joint_limit_h=[1.0 + 0.2 * math.sin(t + j / 2) for j in range(14)],
            velocity=[0.15 * math.cos(0.5 * t + j) for j in range(7)],
            position_desired=[0.3 * math.sin(0.5 * t + j) + 1e-3 for j in range(7)],
            ee_position=[0.5, 0.0, 0.6],
            solve_us=450.0,
            qp_status="solved",
            qp_count=len(names),
            state_seq=seq,
        )
        msg.header.seq, msg.header.stamp = seq, t
        return msg

    def image(self, seq: int, t: float) -> RawImage:
        w, h = self.image_width, self.image_height
        x = np.arange(w)[None, :, None]
        y = np.arange(h)[:, None, None]
        rgb = ((x + y + np.array([0, 85, 170]) + seq) % 256).astype(np.uint8)
        msg = RawImage(frame_id="camera", width=w, height=h, encoding="rgb8", step=3 * w, data=rgb.tobytes())
        msg.timestamp.FromNanoseconds(int(t * 1e9))
        return msg

    def publish(
        self, session: zenoh.Session, match_timeout_s: float = 10.0, on_start: Callable[[], None] | None = None
    ) -> Counter[str]:
        """Publish for duration_s (once every publisher has a matching subscriber); counts per key."""
        pubs = {
            topic.name: self._publisher(session, topic, topic.key(self.robot))
            for topic in (
                topics.JOINT_STATE,
                topics.JOINT_COMMAND,
                topics.CONTROLLER_STATUS,
                topics.CONTROLLER_EVENT,
                topics.CAMERA_IMAGE,
            )
        }
        status_key = topics.service_status_key("simulator", self.robot)
        pubs["sim_status"] = self._publisher(session, topics.SERVICE_STATUS, status_key)
        unknown_key = f"esb/{self.robot}/{UNKNOWN_KEY_SUFFIX}"
        pubs["unknown"] = self._publisher(session, topics.SERVICE_STATUS, unknown_key)
        deadline = time.monotonic() + match_timeout_s
        # zenoh's stub types matching_status as a bool; it is a MatchingStatus
        while not all(p.matching_status.matching for p in pubs.values()):  # type: ignore[attr-defined]
            if time.monotonic() > deadline:
                raise TimeoutError("no subscriber matched the synthetic publishers")
            time.sleep(0.05)
        time.sleep(0.2)  # let the subscriber's routes settle on every hop

        sent: Counter[str] = Counter()

        def put(name: str, key: str, msg_bytes: bytes, seq: int, t: float) -> None:
            pubs[name].put(msg_bytes, attachment=topics.attachment(seq, t, time.time_ns()))
            sent[key] += 1

        if on_start is not None:
            on_start()
        start = time.monotonic()
        next_image = next_status = 0.0
        last_stack = ""
        seq = 0
        while (t := time.monotonic() - start) < self.duration_s:
            seq += 1
            holding = 0.25 * self.duration_s <= t < 0.25 * self.duration_s + 0.03
            put(
                "joint_state",
                topics.JOINT_STATE.key(self.robot),
                self.state(seq, t, holding).SerializeToString(),
                seq,
                t,
            )
            put(
                "joint_command",
                topics.JOINT_COMMAND.key(self.robot),
                self.command(seq, t).SerializeToString(),
                seq,
                t,
            )
            status = self.status(seq, t)
            put(
                "controller_status",
                topics.CONTROLLER_STATUS.key(self.robot),
                status.SerializeToString(),
                seq,
                t,
            )
            if status.stack != last_stack:
                event = pb.ControllerEvent(
                    kind=pb.EVENT_KIND_STACK, stack=status.stack, previous_stack=last_stack or "empty"
                )
                event.header.seq, event.header.stamp = seq, t
                put(
                    "controller_event",
                    topics.CONTROLLER_EVENT.key(self.robot),
                    event.SerializeToString(),
                    seq,
                    t,
                )
                last_stack = status.stack
            if self.images and t >= next_image:
                put(
                    "camera_image",
                    topics.CAMERA_IMAGE.key(self.robot),
                    self.image(seq, t).SerializeToString(),
                    seq,
                    t,
                )
                next_image += IMAGE_PERIOD_S
            if t >= next_status:
                sim = pb.ServiceStatus(service="simulator", state="running")
                sim.header.seq, sim.header.stamp = seq, t
                sim.counters["dropped_messages"] = 0.0
                put("sim_status", status_key, sim.SerializeToString(), seq, t)
                next_status += STATUS_PERIOD_S
            if self.unknown_every and seq % self.unknown_every == 0:
                put("unknown", unknown_key, b"\x00raw" + seq.to_bytes(4, "little"), seq, t)
            sleep = start + seq * PERIOD_S - time.monotonic()
            if sleep > 0:
                time.sleep(sleep)
        for p in pubs.values():
            p.undeclare()
        return sent
