"""The simulator service: MuJoCo iiwa 7 behind an FRI-like joint interface, over Zenoh.

    python -m esb_simulator [--lockstep] [--lockstep-timeout S] [--camera-hz HZ] [--camera-size WxH] [--true-tag]
                            [--mode velocity|torque] [--watchdog-cycles N] [--q0 Q1,...,Q7] [--until SECONDS]
                            [--robot NAME] [--connect EP,...] [--listen EP,...] [--rt-priority N]

Settings come from the robot's section of the system file (--config FILE, default $ESB_CONFIG, else the built-in
default system; esb_config.models: robots[].simulator, camera, mode, start_pose; run.lockstep); each flag
overrides its value:
  --robot NAME           keys live under esb/NAME/ (and the file's robot of that name)
  --lockstep             each cycle waits for the command answering the last state (run.lockstep)
  --lockstep-timeout S   wall time a lockstep cycle waits before it runs anyway, as a miss (simulator.lockstep_timeout)
  --camera-hz HZ         camera rate in simulation time; 0 turns the camera off (camera.rate_hz)
  --camera-size WxH      rendered size (camera.width, camera.height)
  --true-tag             no camera: publish the tag's true pose in the camera frame at the camera rate on
                         simulator/tag instead (esb_simulator.true_tag) (camera.enabled false)
  --mode MODE            velocity (eq. 55) or torque (the command's torque on top of gravity compensation,
                         esb_runtime.fri); a command of the other mode is refused and the robot holds (mode)
  --watchdog-cycles N    hold after N cycles without a fresh command (simulator.watchdog_cycles)
  --q0 Q1,...,Q7         start configuration [rad] (start_pose; default: the arm's own)
  --until SECONDS        stop by itself at this simulation time
  --rt-priority N        SCHED_FIFO priority of the loop (esb_runtime.realtime) (run.rt_priority + 1 under a file)
  --connect / --listen   Zenoh endpoints, repeatable or comma-separated (network.router; esb_runtime.session)

Publishes joint_state every 3 ms of simulation time, camera_image, camera_calibration (about 1 Hz
and with the first frame) and transforms at the camera rate (from a camera process of its own, with
status/camera and alive/camera, restarted when it dies: esb_simulator.camera_process), or with --true-tag
the tag's true pose on simulator/tag, and status/simulator twice a second (wall time); subscribes
joint_command; answers esb.Request "rearm" and "hold" on esb/<robot>/simulator/request. Realtime mode runs the
3 ms cycle on the wall clock; lockstep is deterministic (same commands, same states): each cycle waits for
the command answering the last state, and no camera frame is skipped (one is taken of every state whose seq is
a multiple of camera_every, esb_runtime.frames: the controller, reading the same system file, applies its
detection a fixed number of cycles later). The robot's mode, hold reason and refused commands are on
robot/status (esb.RobotStatus, about 2 Hz of simulation time and at once on a change).
SIGINT/SIGTERM stop it cleanly.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import zenoh
from google.protobuf.message import Message

from esb_config.load import SystemFileError
from esb_config.models import CameraSettings, SimulatorSettings
from esb_config.service import add_config_argument, check_flags, settings_for
from esb_robots.arm import Arm
from esb_robots.catalog import load_arm
from esb_robots.description import DescriptionError
from esb_robots.scene_targets import TaskTargets
from esb_runtime import frames, realtime, topics
from esb_runtime.clock import Clock, clock_for
from esb_runtime.decode import Drops, Rejected, parse_request, rejected_reply
from esb_runtime.modes import Mode, parse_mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.pacing import Wake
from esb_runtime.requests import command_name
from esb_runtime.robot_status import RobotStatusPublisher
from esb_runtime.service import Service, Status
from esb_runtime.session import (
    SessionConfig,
    add_connection_arguments,
    declare_publisher,
    session_config,
)
from esb_runtime.topics import CYCLE_S
from esb_simulator import camera_process
from esb_simulator.camera_process import CameraProcess
from esb_simulator.robot import SimulatedRobot
from esb_simulator.true_tag import TrueTag
from esb_simulator.world import start_specs, take_event

SERVICE = "simulator"


class ConfigError(ValueError):
    """A flag or system file value that cannot be used; the message says which and why."""


_CAMERA, _SIM = CameraSettings(), SimulatorSettings()  # the system's defaults (esb_config.models)


@dataclass
class SimulatorConfig:
    robot: str = topics.DEFAULT_ROBOT
    lockstep: bool = False
    lockstep_timeout_s: float = _SIM.lockstep_timeout  # [s wall time]
    camera_hz: float = _CAMERA.rate_hz  # [Hz of simulation time]; 0: no camera
    camera_width: int = _CAMERA.width  # [px]
    camera_height: int = _CAMERA.height  # [px]
    true_tag: bool = False  # no camera: the tag's true pose on simulator/tag at the camera rate
    watchdog_cycles: int = _SIM.watchdog_cycles
    mode: Mode = Mode.VELOCITY
    arm: Arm = field(default_factory=load_arm)  # the robot and its limits (esb_robots.catalog)
    q0: tuple[float, ...] | None = None  # None: the arm's own start
    until_s: float | None = None
    rt_priority: int = 0  # SCHED_FIFO priority of every thread (esb_runtime.realtime); 0: normal scheduling
    world: tuple[dict, ...] = ()  # the obstacle and task specs the camera's world starts with (esb_simulator.world)
    session: SessionConfig = field(default_factory=SessionConfig.from_network)

    @property
    def clock(self) -> Clock:
        """The clock this simulator runs on (esb_runtime.clock): the wall clock, or the ticks of a lockstep run."""
        return clock_for(self.lockstep, self.lockstep_timeout_s)

    @property
    def camera_every(self) -> int:
        """Cycles between camera frames (30 Hz -> every 11 cycles = 30.3 Hz); 0: no camera."""
        return frames.camera_every(self.camera_hz)

    @classmethod
    def from_args(cls, argv: list[str] | None = None) -> SimulatorConfig:
        """The robot's section of the system file (--config), each flag over its value; ConfigError."""
        try:
            found = settings_for(argv)
        except SystemFileError as exc:
            raise ConfigError(str(exc)) from None
        robot, system = found.robot, found.system
        cam, sim = robot.camera, robot.simulator
        rt = (system.run.rt_priority or 0) if found.from_file else 0
        p = argparse.ArgumentParser(prog="python -m esb_simulator", description=__doc__.split("\n")[0])
        add_config_argument(p)
        p.add_argument("--robot", default=robot.name)
        p.add_argument("--lockstep", action=argparse.BooleanOptionalAction, default=system.run.lockstep)
        p.add_argument("--lockstep-timeout", type=float, default=sim.lockstep_timeout)
        p.add_argument("--camera-hz", type=float, default=cam.rate_hz)
        p.add_argument("--camera-size", default=f"{cam.width}x{cam.height}")
        p.add_argument("--true-tag", action=argparse.BooleanOptionalAction, default=not cam.enabled)
        p.add_argument("--mode", default=robot.mode, help="velocity or torque")
        p.add_argument("--watchdog-cycles", type=int, default=sim.watchdog_cycles)
        p.add_argument("--model", default=robot.model, help="arm: a shipped name or a path")
        p.add_argument("--ee-frame", default=robot.ee_frame)
        p.add_argument("--camera-frame", default=robot.camera_frame)
        p.add_argument("--q0", default=None if robot.start_pose is None else ",".join(map(repr, robot.start_pose)))
        p.add_argument("--until", type=float, default=None)
        realtime.add_priority_flag(p, default=rt + 1 if rt else 0)  # one above the controller (esb up)
        add_connection_arguments(p)
        a = p.parse_args(argv)
        try:
            width, height = (int(v) for v in a.camera_size.lower().split("x"))
        except ValueError:
            raise ConfigError(f"--camera-size {a.camera_size!r}: expected WIDTHxHEIGHT, e.g. 320x240") from None
        if a.camera_hz < 0:
            raise ConfigError(f"--camera-hz {a.camera_hz:g}: must be >= 0 (0 turns the camera off)")
        try:
            check_flags(
                CameraSettings,
                dict(rate_hz=a.camera_hz or cam.rate_hz, width=width, height=height),
                {"width": "--camera-size", "height": "--camera-size", "rate_hz": "--camera-hz"},
            )
            settings = check_flags(
                SimulatorSettings, dict(watchdog_cycles=a.watchdog_cycles, lockstep_timeout=a.lockstep_timeout)
            )
        except SystemFileError as exc:
            raise ConfigError(str(exc)) from None
        try:
            arm = load_arm(a.model, a.ee_frame, a.camera_frame)
        except DescriptionError as exc:
            raise ConfigError(f"--model: {exc}") from None
        q0 = None
        if a.q0:
            try:
                q0 = tuple(float(v) for v in a.q0.split(","))
            except ValueError:
                raise ConfigError(f"--q0 {a.q0!r}: expected {arm.nv} comma-separated angles in rad") from None
            if not arm.within_limits(np.array(q0)):
                ranges = ", ".join(f"{lo:.3f}..{hi:.3f}" for lo, hi in zip(arm.lower, arm.upper, strict=True))
                raise ConfigError(
                    f"--q0 {a.q0!r}: needs {arm.nv} finite angles within {arm.name}'s joint limits [{ranges}] rad"
                )
        try:
            mode = parse_mode(a.mode)
        except ValueError as exc:
            raise ConfigError(f"--mode: {exc}") from None
        return cls(
            robot=a.robot,
            lockstep=a.lockstep,
            lockstep_timeout_s=settings.lockstep_timeout,
            camera_hz=a.camera_hz,
            camera_width=width,
            camera_height=height,
            true_tag=a.true_tag,
            watchdog_cycles=settings.watchdog_cycles,
            mode=mode,
            arm=arm,
            q0=q0,
            until_s=a.until,
            rt_priority=a.rt_priority,
            world=start_specs(robot, found.from_file),
            session=session_config(a, system.network, lockstep=a.lockstep),
        )


class SimulatorService:
    """The simulated robot and its camera behind the joint interface, on the session of `service`."""

    def __init__(self, config: SimulatorConfig, service: Service) -> None:
        self.config = config
        self.clock = clock = config.clock
        q0 = np.array(config.q0 if config.q0 is not None else config.arm.q0, float)
        self.robot = SimulatedRobot(q0, config.watchdog_cycles, clock.lockstep, config.mode, arm=config.arm)
        self._wrong_mode_said = 0  # wrong-mode commands when the last line about them was printed
        self.counters = dict(
            dropped_messages=0,
            cycles=0,
            deadline_misses=0,
            lateness_ms_max=0.0,
            lateness_ms_mean=0.0,
            camera_frames=0,
            camera_frames_skipped=0,
            camera_errors=0,
            true_tags=0,
        )
        # Where the loop's wall time goes [s in all]: the physics, publishing the states, waiting for the
        # command (lockstep) or the next period (realtime), and waiting for the camera to take a snapshot.
        self.time_s = dict(physics=0.0, publish=0.0, wait=0.0, frame=0.0)
        self.drops = Drops()  # every payload goes through the decode boundary (esb_runtime.decode)
        self._lateness_sum = 0.0
        self._lateness_n = 0
        self._last_command_header_seq: int | None = None
        robot = config.robot
        self.session = service.session
        self._status = service.status
        self._pubs = {
            t.name: declare_publisher(self.session, t, t.key(robot), lossless=clock.lossless)
            for t in (
                topics.JOINT_STATE,
                topics.ROBOT_STATUS,
                topics.CAMERA_IMAGE,
                topics.CAMERA_CALIBRATION,
                topics.TRANSFORMS,
                topics.TRUE_TAG,
            )
        }
        # Registered: undeclared before the session closes, or its callback thread can keep the process alive.
        # On ticks the loop polls without pause for the command: no callback (it would wait for the loop's GIL).
        self._commands = service.register(clock.newest(self.session, topics.JOINT_COMMAND.key(robot)))
        self._published: dict[int, int] = {}  # state seq -> publication wall_ns, for the command round trip
        self._arrived: tuple[pb.JointCommand, int] | None = None  # newest command and its arrival wall_ns
        self._requests = self.session.declare_queryable(
            topics.simulator_request_key(robot), zenoh.handlers.FifoChannel(16)
        )
        # the controller's obstacle changes, for the camera's world (visual only: esb_simulator.world); a FIFO polled
        # by the loop, as the requests are
        self.robot.world = TaskTargets(list(config.world))
        self._events = service.register(
            self.session.declare_subscriber(topics.CONTROLLER_EVENT.key(robot), zenoh.handlers.FifoChannel(256))
        )
        has_frames = bool(config.camera_every)
        self.camera = self._start_camera() if has_frames and not config.true_tag else None
        self.true_tag = None
        self._robot_status = RobotStatusPublisher(self._put_robot_status)
        if has_frames and config.true_tag:
            self.true_tag = TrueTag(self.robot.physics.model, config.camera_width, config.camera_height)
        # after the camera's start-up (about a second), or the first cycle would count as a miss
        self.pacer = clock.pacer(CYCLE_S)

    def _start_camera(self) -> CameraProcess:
        """Rendering in a process of its own: no GIL shared with the loop, and in lockstep it overlaps the
        controller's step (the image depends only on the snapshot, so lockstep stays deterministic)."""
        cfg = self.config
        nice = self.clock.pick(wall=camera_process.NICE, ticks=0)  # ticks wait for every frame: no lower share
        model = self.robot.physics.model
        return CameraProcess(
            cfg.robot,
            cfg.session,
            cfg.camera_width,
            cfg.camera_height,
            model.nq,
            arm=cfg.arm,
            nice=nice,
            lossless=self.clock.lossless,
        )

    def run(self, stop: threading.Event) -> None:
        """Cycle until `stop` is set or the simulation time reaches --until."""
        cfg = self.config
        every = cfg.camera_every if (self.camera or self.true_tag) else 0
        spent = self.time_s
        clock = time.perf_counter
        self._publish_state(None)
        self.pacer.start()
        while not stop.is_set():
            t0 = clock()
            wake = self.pacer.wait(self._poll_command, self.robot.seq)
            t1 = clock()
            self._account(wake)
            self._serve_requests()
            self._take_events()
            self.robot.cycle(wake.command)
            self.counters["cycles"] += 1
            if self.robot.watchdog.wrong_mode_commands > self._wrong_mode_said:
                self._say_wrong_mode()
            t2 = clock()
            frame = frames.is_frame(self.robot.seq, every)
            self._publish_state(wake.command)
            t3 = clock()
            if frame:
                self._take_frame()
            spent["wait"] += t1 - t0
            spent["physics"] += t2 - t1
            spent["publish"] += t3 - t2
            spent["frame"] += clock() - t3
            self._status.maybe_publish(time.monotonic(), self._status_report)
            if cfg.until_s is not None and self.robot.physics.time >= cfg.until_s - 1e-9:
                break
        self._status.publish(self._status_report())

    def _say_wrong_mode(self) -> None:
        """The event of commands in the other mode, on stderr: at the first and at 10, 100, 1000, ... of them
        (every cycle's would flood the log; the count is in every JointState and in the status)."""
        wd = self.robot.watchdog
        n = wd.wrong_mode_commands
        if self._wrong_mode_said == 0 or n >= 10 * max(self._wrong_mode_said, 1):
            print(f"esb_simulator: holding, {n} command(s) refused: {wd.last_rejection}", file=sys.stderr, flush=True)
            self._wrong_mode_said = n

    def _take_frame(self) -> None:
        snapshot = self.robot.snapshot()
        if self.camera is not None:  # ticks: no frame may be skipped, the controller waits for its detection
            self.camera.submit(snapshot, self.clock.timeout_s)
        if self.true_tag is not None:
            msg = self.true_tag.detection(snapshot)
            self._put(topics.TRUE_TAG, msg, msg.header.seq, snapshot.stamp)
            self.counters["true_tags"] += 1

    def close(self) -> None:
        """Stop the camera; the service closes the Zenoh side."""
        if self.camera is not None:
            self.camera.close()

    def _put(self, topic: topics.Topic, msg: Message, seq: int, stamp: float) -> None:
        self._pubs[topic.name].put(msg.SerializeToString(), attachment=topics.attachment(seq, stamp, time.time_ns()))

    def _put_robot_status(self, msg: pb.RobotStatus) -> None:
        self._put(topics.ROBOT_STATUS, msg, msg.header.seq, msg.header.stamp)

    def _publish_state(self, command: pb.JointCommand | None) -> None:
        state = self.robot.joint_state(time.time_ns())
        if command is not None and self._arrived is not None and self._arrived[0] is command:
            published = self._published.get(command.state_seq)
            state.command_state_seq = command.state_seq
            if published is not None:
                state.command_latency_us = (self._arrived[1] - published) / 1e3
        self._published[state.header.seq] = state.header.wall_ns
        self._published.pop(state.header.seq - 64, None)  # 0.2 s of history is plenty
        self._put(topics.JOINT_STATE, state, self.robot.seq, self.robot.physics.time)
        self._robot_status.offer(self.robot.robot_status(self.config.camera_every, state.header.wall_ns))

    def _poll_command(self) -> pb.JointCommand | None:
        got = self._commands.try_recv()
        if got is None:
            return None
        arrived_ns, sample = got
        command = self.drops.take(topics.JOINT_COMMAND, sample.payload.to_bytes(), joints=self.config.arm.nv)
        if command is None:
            self.counters["dropped_messages"] += 1
            return None
        self._arrived = (command, arrived_ns)
        return command

    def _account(self, wake: Wake) -> None:
        # On ticks a cycle is late only when the command answering the last state did not come (timeout_s).
        self.counters["deadline_misses"] += int(wake.missed)
        ms = wake.lateness_s * 1e3
        self._lateness_sum += ms
        self._lateness_n += 1
        self.counters["lateness_ms_max"] = max(self.counters["lateness_ms_max"], ms)

    def _take_events(self) -> None:
        while (sample := self._events.try_recv()) is not None:
            take_event(self.robot.world, self.drops, sample.payload.to_bytes())

    def _serve_requests(self) -> None:
        while (query := self._requests.try_recv()) is not None:
            reply = self._handle(query)
            query.reply(query.key_expr, reply.SerializeToString())
            query.drop()

    def _handle(self, query: zenoh.Query) -> pb.Reply:
        try:
            request = parse_request(query.payload.to_bytes() if query.payload is not None else None)
        except Rejected as exc:
            self.drops.count(exc)
            self.counters["dropped_messages"] += 1
            return rejected_reply(exc)
        wd = self.robot.watchdog
        kind = request.WhichOneof("command")
        if kind == "rearm":  # idempotent: afterwards no hold is in force (esb_runtime.watchdog)
            released = wd.rearm()
            return pb.Reply(ok=True, result=json.dumps({"state": wd.state.value, "released": released}))
        if kind == "hold":
            wd.hold(self.robot.physics.q, f"operator hold: {request.hold.reason or 'requested'}")
            return pb.Reply(ok=True, result=json.dumps({"state": wd.state.value}))
        name = command_name(request)
        return pb.Reply(ok=False, error=f"unknown command {name!r}; the simulator knows rearm, hold")

    def _status_report(self) -> Status:
        wd = self.robot.watchdog
        c = self.counters
        cam = self.camera
        if cam is not None:
            c.update(
                camera_frames=cam.frames,
                camera_frames_skipped=cam.skipped,
                camera_errors=cam.errors,
                camera_render_ms_mean=cam.render_ms_mean,
                camera_render_ms_max=cam.render_ms_max,
                camera_alive=float(cam.alive),
                camera_restarts=cam.restarts,
            )
        if self._lateness_n:
            c["lateness_ms_mean"] = self._lateness_sum / self._lateness_n
        if c["cycles"]:
            c.update({f"{name}_us_mean": s / c["cycles"] * 1e6 for name, s in self.time_s.items()})
        if isinstance(cam, CameraProcess):
            c["camera_wait_s"] = cam.waited_s
        counters = dict(
            c,
            holds=wd.holds,
            rejected_commands=wd.rejected_commands,
            wrong_mode_commands=wd.wrong_mode_commands,
            ignored_commands=wd.ignored_commands,
            guard_steps=self.robot.physics.guard_steps,
            sim_time=self.robot.physics.time,
            **self.drops.counters(),
        )
        message = wd.status_message
        if cam is not None and cam.message:  # the robot does not depend on the camera: a message, not a state
            message = f"{message}; {cam.message}" if message else cam.message
        return Status(wd.state.value, message, counters, self.robot.physics.time, self.robot.seq)


def main(argv: list[str] | None = None) -> int:
    try:
        config = SimulatorConfig.from_args(argv)
    except ConfigError as exc:
        print(f"esb_simulator: {exc}", file=sys.stderr)
        return 2
    service = Service.open(SERVICE, config.robot, config.session, config.rt_priority)
    if service is None:
        return 1
    with service:
        try:
            simulator = SimulatorService(config, service)
        except Exception as exc:  # e.g. no GL
            print(f"esb_simulator: cannot start: {exc}", file=sys.stderr)
            return 1
        arm = config.arm
        print(
            f"esb_simulator: robot {config.robot}, model {arm.name} ({arm.nv} joints: {', '.join(arm.joint_names)}), "
            f"mode {config.mode.value}{config.clock.pick(wall='', ticks=', lockstep')}",
            flush=True,
        )
        # After start-up (the camera process already runs: it must not inherit SCHED_FIFO).
        service.enter_realtime()
        try:
            simulator.run(service.stop)
        finally:
            simulator.close()
    return 0
