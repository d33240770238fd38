"""The simulator service's lockstep cycle without its transport: SimulatedRobot, and its camera or true tag.

The order is esb_simulator.service.SimulatorService.run's in lockstep: the command answering the latest state in,
one cycle of the robot (watchdog and physics), the new JointState out (and its RobotStatus when due), then on the
states a frame is taken of (every ``camera_every`` cycles by seq, esb_runtime.frames) the frame: the snapshot
rendered by a CameraStream, the camera process's own (calibration, transforms and image, with its seq numbers), or
with --true-tag the tag's true pose on simulator/tag. The first state (seq 1, t = 0) goes out before any command,
as the service's does.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from google.protobuf.message import Message

from esb_inprocess.frames import FrameWorker
from esb_inprocess.wire import Wire, take
from esb_robots.mujoco_scene import scene_model
from esb_robots.scene_targets import TaskTargets
from esb_runtime import frames, topics
from esb_runtime.decode import Drops
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.robot_status import RobotStatusPublisher
from esb_runtime.service import Status
from esb_simulator.camera_stream import CameraStream
from esb_simulator.robot import SimulatedRobot
from esb_simulator.service import SimulatorConfig
from esb_simulator.true_tag import TrueTag
from esb_simulator.world import take_event


class SimulatorBlock:
    """The robot of `config` (a lockstep one) publishing on `wire`; frames go to `wire` as the camera's would,
    rendered by a FrameWorker, each due `frame_delay` cycles after its state (the controller's tag delay)."""

    def __init__(self, config: SimulatorConfig, wire: Wire, frame_delay: int) -> None:
        self.config = config
        self.wire = wire
        q0 = np.array(config.q0 if config.q0 is not None else config.arm.q0, float)
        self.robot = SimulatedRobot(q0, config.watchdog_cycles, True, config.mode, arm=config.arm)
        self.robot.world = TaskTargets(list(config.world))
        self.every = config.camera_every
        self.frame_delay = frame_delay
        self.frames: FrameWorker | None = None
        self.true_tag: TrueTag | None = None
        if self.every and config.true_tag:
            self.true_tag = TrueTag(self.robot.physics.model, config.camera_width, config.camera_height)
        elif self.every:
            model, width, height = scene_model(config.arm), config.camera_width, config.camera_height
            self.frames = FrameWorker(lambda: CameraStream(model, width, height, self._put))
        self.cycles = 0
        # [s of wall time] where the cycles went; frame_wait: waiting for the frame worker's detections
        self.time_s = dict(physics=0.0, publish=0.0, frame=0.0, frame_wait=0.0)
        self._published_ns: dict[int, int] = {}  # state seq -> wall_ns of its publication (command round trip)
        self._wrong_mode_said = 0
        self.drops = Drops()  # the commands dropped at the decode boundary, by reason
        self.dropped_messages = 0
        self._robot_status = RobotStatusPublisher(self._put_robot_status)

    def on_event(self, payload: bytes, _seq: int) -> None:
        """A ControllerEvent: the obstacles the camera shows (esb_simulator.world), as the service takes them."""
        take_event(self.robot.world, self.drops, payload)

    def receive_command(self, payload: bytes) -> pb.JointCommand | None:
        """The command in `payload` through the decode boundary (the service's _poll_command), None if dropped."""
        command = take(self.drops, topics.JOINT_COMMAND, payload, joints=self.config.arm.nv)
        if command is None:
            self.dropped_messages += 1
        return command

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return self.robot.physics.time

    def first_state(self) -> bytes:
        """The JointState published before any command (seq 1, t = 0)."""
        return self._publish_state(None)

    def cycle(self, command: pb.JointCommand | None) -> tuple[bytes, bool]:
        """One cycle with the command answering the latest state: the new state's payload, and whether a frame
        is taken of it (take_frame() then publishes it)."""
        clock = time.perf_counter
        t1 = clock()
        self.robot.cycle(command)
        self.cycles += 1
        if self.robot.watchdog.wrong_mode_commands > self._wrong_mode_said:
            self._say_wrong_mode()
        t2 = clock()
        frame = frames.is_frame(self.robot.seq, self.every)
        payload = self._publish_state(command)
        self.time_s["physics"] += t2 - t1
        self.time_s["publish"] += clock() - t2
        return payload, frame

    def take_frame(self) -> None:
        """Publish the frame of the latest state: the camera's calibration, transforms and image (rendered by the
        frame worker, due frame_delay cycles on), or with --true-tag the tag's true pose; the wire hands them to
        their readers."""
        start = time.perf_counter()
        snapshot = self.robot.snapshot()
        if self.frames is not None:
            self.frames.submit(snapshot, self.robot.seq + self.frame_delay)
        if self.true_tag is not None:
            msg = self.true_tag.detection(snapshot)
            self._put(topics.TRUE_TAG, msg, msg.header.seq, snapshot.stamp)
        self.time_s["frame"] += time.perf_counter() - start

    def frames_due(self, seq: int) -> None:
        """Wait for the frames whose detections the controller applies at the state `seq`."""
        if self.frames is not None:
            start = time.perf_counter()
            self.frames.wait_due(seq)
            self.time_s["frame_wait"] += time.perf_counter() - start

    def close(self) -> None:
        """Finish the frames in flight and release the camera."""
        if self.frames is not None:
            self.frames.close()

    def _put(self, topic: topics.Topic, msg: Message, seq: int, stamp: float) -> None:
        self.wire.put(topic, msg, seq, stamp)

    def _put_robot_status(self, msg: pb.RobotStatus) -> None:
        self.wire.put(topics.ROBOT_STATUS, msg, msg.header.seq, msg.header.stamp, msg.header.wall_ns)

    def _publish_state(self, command: pb.JointCommand | None) -> bytes:
        state = self.robot.joint_state(time.time_ns())
        if command is not None:
            state.command_state_seq = command.state_seq
            published = self._published_ns.pop(command.state_seq, None)
            if published is not None:
                state.command_latency_us = (time.time_ns() - published) / 1e3
        self._published_ns[state.header.seq] = state.header.wall_ns
        payload = self.wire.put(
            topics.JOINT_STATE, state, self.robot.seq, self.robot.physics.time, state.header.wall_ns
        )
        self._robot_status.offer(self.robot.robot_status(self.every, state.header.wall_ns))
        return payload

    def _say_wrong_mode(self) -> None:
        wd = self.robot.watchdog
        n = wd.wrong_mode_commands
        if self._wrong_mode_said == 0 or n >= 10 * max(self._wrong_mode_said, 1):
            print(f"esb_simulator: holding, {n} command(s) refused: {wd.last_rejection}", file=sys.stderr, flush=True)
            self._wrong_mode_said = n

    def camera_status(self) -> Status | None:
        """The camera's own status (the camera process's, esb_simulator.camera_process), None without one."""
        s = self.frames.camera if self.frames is not None else None
        if s is None:
            return None
        counters = dict(
            frames=s.frames,
            skipped=s.skipped,
            errors=s.errors,
            render_ms_mean=s.render_ms_mean,
            render_ms_max=s.render_ms_max,
            state_seq=self.robot.seq,
        )
        return Status("running", counters=counters, stamp=self.time, seq=self.robot.seq)

    def status(self) -> Status:
        wd = self.robot.watchdog
        counters: dict[str, float] = dict(
            dropped_messages=self.dropped_messages,
            cycles=self.cycles,
            holds=wd.holds,
            rejected_commands=wd.rejected_commands,
            wrong_mode_commands=wd.wrong_mode_commands,
            ignored_commands=wd.ignored_commands,
            guard_steps=self.robot.physics.guard_steps,
            sim_time=self.time,
        )
        camera = self.frames.camera if self.frames is not None else None
        if camera is not None:
            counters.update(camera_frames=camera.frames, camera_errors=camera.errors)
        if self.true_tag is not None:
            counters["true_tags"] = self.true_tag.frames
        counters.update(self.drops.counters())
        if self.cycles:
            counters.update({f"{name}_us_mean": s / self.cycles * 1e6 for name, s in self.time_s.items()})
        return Status(wd.state.value, wd.status_message, counters, self.time, self.robot.seq)
