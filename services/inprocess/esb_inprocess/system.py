"""The whole system in one process: simulator, camera and vision, controller, scenario player and recorder.

The same blocks a lockstep `esb up` runs as processes, configured as those processes configure themselves: from the
run's resolved system file (the launcher's system.json) and the very command lines the launcher gives them
(esb_supervisor.launcher.service_commands: `--config <system.json> --robot NAME`), through each service's own config
function (esb_config.service.settings_for under SimulatorConfig.from_args, VisionConfig.from_args,
ControllerServiceConfig.from_args, esb_recorder.cli.recorder_config), stepped in the order the lockstep handshake
imposes on them:

1. the controller holds its safety section (robots[].scenario), warmed up and with its QPs prepared as the service does
   before the first state (esb_controller.warm_up, EsbController.prepare_step); the player adds the scenario's tasks and
   sends its whole timeline ahead (stack.set with "at"), as esb_supervisor.player.ScenarioPlayer does before the
   simulator starts;
2. the simulator publishes its first state (seq 1, t = 0);
3. per cycle: the controller answers the latest state (the tag detections due, the stack changes due, the step),
   then the frame taken of that state, if any, goes through the camera, vision and into the controller's
   lockstep_tags (or the true tag does, without the camera); the simulator steps with the command;
4. until the simulation time reaches `until` [s]; the recorder then writes each block's ServiceStatus and closes.

Every message between blocks is a payload on the Wire (esb_inprocess.wire): serialised and parsed as over Zenoh.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from esb_config.load import SystemFileError, override, to_json
from esb_controller.config import ControllerServiceConfig
from esb_inprocess.controller import ControllerBlock
from esb_inprocess.simulator import SimulatorBlock
from esb_inprocess.vision import VisionBlock
from esb_inprocess.wire import Wire
from esb_recorder import cli as recorder_cli
from esb_recorder.recorder import Recorder, RecorderConfig
from esb_robots import scenario
from esb_runtime import topics
from esb_runtime.images import ImageStorage
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request
from esb_runtime.service import Status
from esb_simulator.service import ConfigError, SimulatorConfig
from esb_supervisor.launcher import UpOptions, service_commands
from esb_vision.config import VisionConfig


class InProcessError(ValueError):
    """A configuration the in-process system cannot run; the message says which and what to do."""


@dataclass(frozen=True)
class RunResult:
    sim_s: float  # simulation time reached [s]
    wall_s: float  # wall time of the cycles [s] (set-up excluded)
    setup_s: float  # wall time building the blocks and playing the scenario's requests [s]
    cycles: int
    rejected: tuple[scenario.StackChange, ...]  # stack changes the controller refused

    @property
    def speed(self) -> float:
        """Simulation seconds per wall second of the cycles."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")


def _argv(command: list[str]) -> list[str]:
    """The flags of a service's command line ([python, -m, module, *flags])."""
    return command[3:]


def lockstep_options(opts: UpOptions) -> UpOptions:
    """`opts` as a lockstep run: the system's run.lockstep set, as `esb up --lockstep` resolves it (rt priority 0)."""
    if opts.lockstep:
        return opts
    return dataclasses.replace(opts, system=override(opts.system, {"run.lockstep": True, "run.rt_priority": 0}))


def _recorder_config(command: list[str], images: ImageStorage | None) -> RecorderConfig:
    parser = argparse.ArgumentParser(prog="python -m esb_recorder", add_help=False)
    recorder_cli.add_arguments(parser)
    try:
        config = recorder_cli.recorder_config(parser.parse_args(_argv(command)))
    except recorder_cli.RecorderError as exc:
        raise InProcessError(f"recorder: {exc}") from None
    return config if images is None else dataclasses.replace(config, images=images)


class InProcessSystem:
    """The blocks of one lockstep run of `sc` with `opts` (UpOptions of `esb up`); `controller_flags` are added to
    the controller's command line (esb sweep's weights: --kappa 1e2, ...)."""

    def __init__(
        self,
        opts: UpOptions,
        sc: scenario.Scenario,
        controller_flags: Sequence[str] = (),
        emit: Callable[[str], None] = print,
        images: ImageStorage | None = None,
    ) -> None:
        if opts.system.network.secure or opts.system.recorder.foxglove:
            raise InProcessError("it runs no Zenoh session: --secure and --foxglove need `esb up`'s processes")
        if opts.robot_section.driver != "simulator":
            raise InProcessError(f"driver {opts.robot_section.driver}: the in-process system runs the simulator")
        started = time.perf_counter()
        self.opts = opts = lockstep_options(opts)
        self.sc = sc
        self.emit = emit
        # The run's system file, as the launcher writes it before any service starts (each reads its section)
        opts.config.parent.mkdir(parents=True, exist_ok=True)
        opts.config.write_text(to_json(opts.system))
        commands = service_commands(opts)
        try:
            sim_config = SimulatorConfig.from_args(_argv(commands["simulator"]))
            ctrl_config = ControllerServiceConfig.from_args([*_argv(commands["controller"]), *controller_flags])
            vision_config = VisionConfig.from_args(_argv(commands["vision"])) if "vision" in commands else None
        except ConfigError as exc:
            raise InProcessError(f"simulator: {exc}") from None
        except SystemFileError as exc:
            raise InProcessError(str(exc)) from None
        if opts.log is not None and opts.log.exists():
            raise InProcessError(f"{opts.log} already exists; choose another --log file")
        rec_config = _recorder_config(commands["recorder"], images) if "recorder" in commands else None
        self.wire = wire = Wire(opts.robot, joints=sim_config.arm.nv)
        self.controller = ControllerBlock(ctrl_config, wire)
        self.vision: VisionBlock | None = None
        if vision_config is not None:
            self.vision = VisionBlock(vision_config, wire)
            wire.route(topics.CAMERA_CALIBRATION, self.vision.on_calibration)
            wire.route(topics.CAMERA_IMAGE, self.vision.on_image)
        tag_topic = topics.TRUE_TAG if ctrl_config.tag_source == "simulator" else topics.TAG_DETECTION
        wire.route(tag_topic, self.controller.on_tag)
        self.simulator = SimulatorBlock(sim_config, wire, ctrl_config.lockstep_tag_delay)  # no GL: no log file
        wire.route(topics.CONTROLLER_EVENT, self.simulator.on_event)  # the obstacles its camera shows
        self.recorder: Recorder | None = None
        if rec_config is not None:
            self.recorder = Recorder(rec_config)
            self.recorder.begin()
            wire.sink = self.recorder
        self.rejected: list[scenario.StackChange] = []
        try:
            self._play_requests()  # the tasks' events are the recording's first messages, as in `esb up`
        except BaseException:
            self._abandon()
            raise
        self._cursor = scenario.TimelineCursor(sc.timeline)
        self._closed = False
        self.setup_s = time.perf_counter() - started

    def _abandon(self) -> None:
        """A run that could not start: the camera released, and no log left behind."""
        self.simulator.close()
        if self.recorder is not None and self.opts.log is not None:
            self.recorder.sink.finish()
            self.opts.log.unlink(missing_ok=True)
            self.recorder = None

    # --- the scenario player's requests --------------------------------------------------------
    def _request(self, command: str, argument: str = "") -> pb.Reply:
        payload = self.controller.request(make_request(command, argument).SerializeToString())
        return pb.Reply.FromString(payload)

    def _command(self, command: str, argument: str = "", what: str = "") -> object:
        reply = self._request(command, argument)
        if not reply.ok:
            raise InProcessError(f"the controller rejected {what or command}: {reply.error}")
        return json.loads(reply.result) if reply.result else None

    def _play_requests(self) -> None:
        """What ScenarioPlayer.install_tasks and schedule_timeline send, to a fresh controller."""
        held = self._command("obstacle.list") if self.sc.obstacles else {}
        present = {o["name"] for o in held.get("obstacles", [])} if isinstance(held, dict) else set()
        for obstacle in self.sc.obstacles:  # before the tasks that name them; one held at start-up moved to it
            command = "obstacle.move" if obstacle["name"] in present else "obstacle.add"
            self._command(command, json.dumps(obstacle), f"obstacle {obstacle['name']!r} of {self.sc.path.name}")
        listing = self._command("task.list")
        fixed = set(listing.get("fixed", [])) if isinstance(listing, dict) else set()
        specs = [t for t in self.sc.all_tasks if t["name"] not in fixed]
        for spec in specs:
            self._command("task.add", json.dumps(spec), f"task {spec['name']!r} of {self.sc.path.name}")
        kept = [t["name"] for t in self.sc.all_tasks if t["name"] in fixed]
        self.emit(
            f"added {len(specs)} task(s): {', '.join(t['name'] for t in specs)}"
            + (f"; fixed at controller start-up: {', '.join(kept)}" if kept else "")
        )
        for change in self.sc.timeline:
            if change.time > self.opts.until:
                continue
            reply = self._request("stack.set", json.dumps({"stack": change.stack, "at": change.time}))
            if not reply.ok:
                self.rejected.append(change)
                self.emit(f"stack {change.stack!r} at {change.time:g} s: REJECTED: {reply.error or 'no reason given'}")

    def _report_due(self, t: float) -> None:
        for change in self._cursor.due(t):
            if change not in self.rejected:
                self.emit(f"t={t:7.3f} s  stack {change.stack!r}: applied (scheduled at {change.time:g} s)")

    # --- the run -------------------------------------------------------------------------------
    def run(self, progress: Callable[[float], None] | None = None) -> RunResult:
        """Cycle until the simulation time reaches opts.until; `progress(sim_time)` is called every 100 cycles."""
        sim, controller, until = self.simulator, self.controller, self.opts.until
        started = time.perf_counter()
        state, frame = sim.first_state(), False
        try:
            while True:
                sim.frames_due(sim.robot.seq)  # the detections this state's answer applies are in
                answer = controller.on_state(state)
                if frame:
                    sim.take_frame()
                t = sim.time
                self._report_due(t)
                if t >= until - 1e-9:
                    break
                command = sim.receive_command(answer) if answer is not None else None
                controller.prepare()  # one piece ahead, in what is the service's idle time between states
                state, frame = sim.cycle(command)
                if progress is not None and sim.cycles % 100 == 0:
                    progress(sim.time)
        finally:
            wall_s = time.perf_counter() - started
            self.close()
        return RunResult(
            sim_s=sim.time, wall_s=wall_s, setup_s=self.setup_s, cycles=sim.cycles, rejected=tuple(self.rejected)
        )

    def close(self) -> None:
        """Each block's final ServiceStatus, then the recording's end; idempotent."""
        if self._closed:
            return
        self._closed = True
        wire = self.wire
        self.simulator.close()  # the frames in flight first: they are recorded too
        wire.put_status("simulator", self.simulator.status())
        wire.put_status("controller", self.controller.status())
        camera = self.simulator.camera_status()
        if camera is not None:
            wire.put_status("camera", camera)
        if self.vision is not None:
            wire.put_status("vision", self.vision.status())
        if self.recorder is not None:
            wire.put_status("recorder", Status("stopped", str(self.opts.log), self.recorder.counters()))
            self.recorder.end()
            self.recorder = None
