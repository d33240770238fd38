"""The Franka FR3 driver: the robot behind the simulator's joint interface, over Zenoh, driven through libfranka.

    python -m esb_franka [--config FILE] [--robot NAME] [--robot-ip IP] [--mode velocity|torque]
                         [--watchdog-cycles N] [--realtime auto|enforce|ignore] [--speed-fraction F]
                         [--rt-priority N] [--connect EP,...] [--listen EP,...] [--session-mode MODE]

Its settings are its robot's section of the system file (--config, default $ESB_CONFIG, else the built-in
default; `esb up --driver franka` gives it the run's): robots[].franka.ip, .franka.realtime (auto: libfranka's
real-time check ignored on a loopback address, enforced otherwise), .franka.speed_fraction (0.9: the fastest a
joint is commanded, as a fraction of its speed limit; 0.1 for first runs on a robot), .mode,
.simulator.watchdog_cycles, run.rt_priority (one above the controller's) and the network section; each flag
overrides its field (esb_franka.config).

It speaks the simulator's contract (esb_simulator.service), so that the controller, the recorder, `esb` and the
logs work unchanged: a JointState on esb/<robot>/joint_state every 3 ms of the robot's clock (every third libfranka
cycle; header.stamp is the robot's time [s]), its esb.RobotStatus (mode, hold reason, refused commands) on
esb/<robot>/robot/status about twice a second and at once on a change, the JointCommands on
esb/<robot>/joint_command, taken in the millisecond they arrive, through the simulator's command check and watchdog
(esb_runtime.watchdog) at the FR3's limits, the requests "hold", "rearm" and "recover" on
esb/<robot>/simulator/request (so that `esb sim hold|rearm` work as they are), its esb.ServiceStatus on
esb/<robot>/status/franka and the liveliness token esb/<robot>/alive/franka.

Between two JointStates it runs libfranka's 1 kHz loop (readOnce, the motion shaping of esb_franka.motion,
writeOnce) in this one thread. Faults:

* the controller silent (no fresh command for N cycles): the watchdog holds, and the arm brakes within its
  limits onto the held position (esb_franka.motion);
* a reflex or a libfranka error (esb_franka.fci.FciError): state "fault", the reason in the RobotStatus's
  hold_reason, in the status and on stderr; the driver keeps publishing the robot's state (holding) and waits for
  "recover" (`esb robot recover`: libfranka's automatic error recovery), then a good command runs it again;
* a lost connection: state "disconnected" and its reason; it reconnects with a backoff (0.5 s doubling to 5 s),
  then waits for the controller's commands as at start-up.

Status counters: rate_hz (libfranka cycles per wall second over the last status period), success_rate and
success_rate_min (libfranka's control_command_success_rate in a motion, now and the least since its first
SUCCESS_RATE_WARMUP cycles: libfranka's figure starts at 0),
missed_cycles (robot milliseconds without a cycle of ours), round_trip_p50_us / p99_us (a JointState published
-> the command that answers it written to libfranka, over the last period), loop_p50_us / p99_us / max_us (the
driver's own time per cycle: readOnce returned -> writeOnce returned), reflexes, reconnects and the watchdog's
counters, as the simulator's.
"""

from __future__ import annotations

import json
import sys
import threading
import time

import numpy as np
import zenoh

from esb_franka.config import ConfigError, FrankaConfig
from esb_franka.fci import FciError, FciLink, Measured, is_loopback
from esb_franka.motion import STEP_S, TorqueShaper, VelocityShaper, fr3_guard
from esb_robots import fr3
from esb_runtime import topics
from esb_runtime.command_check import CommandLimits
from esb_runtime.decode import Rejected, parse_request, rejected_reply
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import command_name
from esb_runtime.robot_status import RobotStatusPublisher, joint_mode
from esb_runtime.service import Service, Status
from esb_runtime.session import PolledLatest, declare_publisher
from esb_runtime.watchdog import Setpoint, Watchdog

SERVICE = topics.FRANKA_SERVICE
CYCLE_MS = round(topics.CYCLE_S * 1000)  # libfranka cycles per JointState
RECONNECT_S = (0.5, 5.0)  # [s] first and longest wait between two connection attempts
SUCCESS_RATE_WARMUP = 200  # libfranka cycles of a motion before its control_command_success_rate counts
SWITCH_INTERVAL_S = 1e-4  # [s] Python's thread switch interval in the driver (main())
STOP_BRAKE_S = 1.0  # [s] at most, braking before a motion is ended on shutdown
LIMITS = CommandLimits(
    fr3.POSITION_LOWER.copy(),
    fr3.POSITION_UPPER.copy(),
    fr3.VELOCITY_LIMITS.copy(),
    fr3.TORQUE_LIMITS.copy(),
    fr3.JOINT_NAMES,
)


class FrankaDriver:
    """One FR3 behind the joint interface, on the session of `service` (module docstring)."""

    def __init__(self, config: FrankaConfig, service: Service, connect: type[FciLink] = FciLink) -> None:
        self.config = config
        self._service = service
        self._connect = connect
        self._enforce = config.realtime == "enforce" or (config.realtime == "auto" and not is_loopback(config.robot_ip))
        session = service.session
        robot = config.robot
        self._state_pub = declare_publisher(session, topics.JOINT_STATE, topics.JOINT_STATE.key(robot))
        status_pub = declare_publisher(session, topics.ROBOT_STATUS, topics.ROBOT_STATUS.key(robot))
        self._robot_status = RobotStatusPublisher(
            lambda m: status_pub.put(
                m.SerializeToString(), attachment=topics.attachment(m.header.seq, m.header.stamp, m.header.wall_ns)
            )
        )
        # polled, no Python callback: libfranka holds the GIL in readOnce and runs this thread at SCHED_FIFO 99
        self._commands = service.register(PolledLatest(session, topics.JOINT_COMMAND.key(robot)))
        self._requests = service.register(
            session.declare_queryable(topics.simulator_request_key(robot), zenoh.handlers.FifoChannel(16))
        )
        self.watchdog = Watchdog(np.array(fr3.DEFAULT_Q0), config.watchdog_cycles, LIMITS, config.mode)
        self.link: FciLink | None = None
        self.fault = ""  # the reason of the fault in force ("" none)
        self.disconnected = "not connected yet"  # why there is no link ("" connected)
        self.seq = 0  # of the latest JointState
        self._t0_ms: int | None = None  # the robot's clock [ms] 3 ms before the first JointState (seq 1, stamp 0.003)
        self._published_ms = 0  # the robot's clock [ms] of the latest JointState
        self.last: Measured | None = None
        self._since_s = 0.0  # [s] since the setpoint in force was taken
        self._cycle_command: pb.JointCommand | None = None  # the last command taken since the last JointState
        self._published: dict[int, int] = {}  # state seq -> its publication wall_ns
        self._answer: tuple[int, int] | None = None  # (state_seq, its publication wall_ns) to time when written
        self._arrived: tuple[pb.JointCommand, int] | None = None
        self._round_trips: list[float] = []  # [us] this status period
        self._loop_us: list[float] = []  # [us] readOnce returned -> writeOnce returned, this status period
        self._cycles_at_report = (0, time.monotonic())
        self.counters: dict[str, float] = dict(
            cycles=0,
            missed_cycles=0,
            rate_hz=0.0,
            success_rate=0.0,
            success_rate_min=1.0,
            round_trip_p50_us=0.0,
            round_trip_p99_us=0.0,
            loop_p50_us=0.0,
            loop_p99_us=0.0,
            loop_max_us=0.0,
            reflexes=0,
            reconnects=0,
            dropped_messages=0,
            guard_steps=0,
        )
        guard = fr3_guard(config.speed_fraction)
        self._motion_cycles = 0  # libfranka cycles since the motion in force started (0: none)
        self._velocity = VelocityShaper(guard)
        self._torque = TorqueShaper(guard)

    # -- the loop -----------------------------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        """Connect, run motions, hold on faults, reconnect, until `stop` is set."""
        delay = RECONNECT_S[0]
        try:
            while not stop.is_set():
                if self.link is None:
                    if not self._open():
                        self._wait(stop, delay)
                        delay = min(2 * delay, RECONNECT_S[1])
                        continue
                    delay = RECONNECT_S[0]
                try:
                    if self.fault:
                        self._faulted(stop)  # returns once recovered, or stopped
                    else:
                        self._motion(stop)  # returns once stopped
                except FciError as fault:
                    self._on_fault(fault)
        finally:
            if self.link is not None:
                self.link.stop()
            self._service.status.publish(self._report())

    def _open(self) -> bool:
        try:
            self.link = self._connect(self.config.robot_ip, self._enforce)
            self.last = self.link.read()
        except FciError as fault:
            self.link = None
            if fault.reason != self.disconnected:  # once per reason, not at every attempt
                self._say(f"cannot reach the robot at {self.config.robot_ip}: {fault.reason}; retrying")
            self.disconnected = fault.reason
            return False
        if self.counters["cycles"]:  # a reconnection: the robot stopped meanwhile, start over as at start-up
            self.counters["reconnects"] += 1
            self.watchdog.rearm()
            self.watchdog.setpoint = Setpoint.hold(self.last.q)
        self.disconnected = ""
        self._say(f"connected to the robot at {self.config.robot_ip} (mode {self.config.mode.value})")
        return True

    def _wait(self, stop: threading.Event, seconds: float) -> None:
        """Disconnected: requests answered and the status published while waiting."""
        end = time.monotonic() + seconds
        while not stop.is_set() and time.monotonic() < end:
            self._serve_requests()
            self._service.status.maybe_publish(time.monotonic(), self._report)
            time.sleep(0.02)

    def _motion(self, stop: threading.Event) -> None:
        """One libfranka motion: from the held position until stop (or an FciError)."""
        assert self.link is not None and self.last is not None
        wd = self.watchdog
        if not wd.holding:  # a fresh start: hold where the robot is until a command comes
            wd.setpoint = Setpoint.hold(self.last.q)
        self.link.start(self.config.mode)
        self._velocity.reset(np.zeros(7))
        self._torque.reset()
        self.counters["success_rate_min"] = 1.0
        self._motion_cycles = 0
        braking_until: float | None = None
        clock = time.perf_counter
        while True:
            state, period_s = self.link.read_control()
            read_at = clock()
            self.last = state
            steps = max(1, round(period_s / STEP_S))
            self.counters["cycles"] += 1
            self._motion_cycles += 1
            self.counters["missed_cycles"] += steps - 1
            self._since_s += period_s
            self._maybe_cycle(state)
            if stop.is_set() and braking_until is None:
                wd.hold(state.q, "driver stopping")
                braking_until = time.monotonic() + STOP_BRAKE_S
            command = self._command(state)
            at_rest = np.abs(state.dq).max() < 5e-3 and (
                self.config.mode is Mode.TORQUE or np.abs(command).max() < 1e-3
            )
            if braking_until is not None and (at_rest or time.monotonic() > braking_until):
                self.link.write(np.zeros(7), finished=True)
                return
            self.link.write(command)
            self._loop_us.append((clock() - read_at) * 1e6)
            if self._answer is not None:
                self._round_trips.append((time.time_ns() - self._answer[1]) / 1e3)
                self._answer = None

    def _command(self, state: Measured) -> np.ndarray:
        setpoint = self.watchdog.setpoint
        if self.config.mode is Mode.TORQUE:
            assert self.link is not None
            mass, coriolis = self.link.dynamics(state)
            return self._torque.step(setpoint, state.q, state.dq, mass, coriolis)
        return self._velocity.step(setpoint, state.q, self._since_s)

    def _maybe_cycle(self, state: Measured) -> None:
        """Every millisecond: a command that came is taken at once (it is applied in this cycle's write). A cycle
        when 3 ms of the robot's clock have passed since the last JointState; its seq counts the cycles of the
        robot's clock, so that seq and stamp advance together (3 ms a seq) as the simulator's do: where
        libfranka lost cycles, the seqs of the states not published are skipped."""
        command = self._poll_command()
        if command is not None:
            self._take(state, command)
        now_ms = round(state.time_s * 1000)
        if self._t0_ms is None:
            self._t0_ms = self._published_ms = now_ms - CYCLE_MS
        due = (now_ms - self._published_ms) // CYCLE_MS
        if due >= 1:
            self._published_ms += due * CYCLE_MS
            self._cycle(state, due)

    def _take(self, state: Measured, command: pb.JointCommand) -> None:
        """The command through the watchdog (checked against the latest JointState's seq)."""
        wd = self.watchdog
        taken = wd.last_command_seq
        wd.step(self.seq, state.q, command)
        self._cycle_command = command
        if wd.last_command_seq != taken:
            self._since_s = 0.0
            published = self._published.get(command.state_seq)
            if published is not None:
                self._answer = (command.state_seq, published)

    def _cycle(self, state: Measured, cycles: int) -> None:
        """Every 3 ms of the robot's clock: the watchdog's timeout, the requests, a JointState (`cycles` 3 ms
        cycles after the last one)."""
        self.watchdog.step(self.seq, state.q, None)
        command, self._cycle_command = self._cycle_command, None
        self._serve_requests()
        self._publish_state(state, command, cycles)
        if self._motion_cycles > SUCCESS_RATE_WARMUP:  # in a motion, past libfranka's figure's start
            self.counters["success_rate"] = state.success_rate
            self.counters["success_rate_min"] = min(self.counters["success_rate_min"], state.success_rate)
        self._service.status.maybe_publish(time.monotonic(), self._report)

    def _faulted(self, stop: threading.Event) -> None:
        """After a reflex: the robot's state published (holding, the reason) until a recover request."""
        assert self.link is not None
        self._motion_cycles = 0
        while not stop.is_set():
            state = self.link.read()
            self.last = state
            self._maybe_cycle(state)
            if not self.fault:  # a recover request succeeded
                return

    def _on_fault(self, fault: FciError) -> None:
        if fault.kind == "network":
            self._say(f"connection lost: {fault.reason}; reconnecting")
            self.disconnected = fault.reason
            if self.link is not None:
                self.link.stop()
            self.link = None
        else:
            self.counters["reflexes"] += 1
            self.fault = fault.reason
            self._say(f"fault, holding: {fault.reason}; recover with `esb robot recover`")
        wd = self.watchdog
        q = self.last.q if self.last is not None else wd.setpoint.q_d
        wd.hold(q, f"robot fault: {fault.reason}" if fault.kind != "network" else f"disconnected: {fault.reason}")
        self._service.status.publish(self._report())  # the event, at once

    # -- Zenoh side ---------------------------------------------------------------------------------------------

    def _poll_command(self) -> pb.JointCommand | None:
        got = self._commands.try_recv()
        if got is None:
            return None
        arrived_ns, sample = got
        try:
            command = topics.decode(topics.JOINT_COMMAND, sample.payload.to_bytes())
        except topics.DecodeError:
            self.counters["dropped_messages"] += 1
            return None
        self._arrived = (command, arrived_ns)
        return command

    def _publish_state(self, state: Measured, command: pb.JointCommand | None, cycles: int) -> None:
        self.seq += cycles
        assert self._t0_ms is not None
        stamp = state.time_s - self._t0_ms / 1000  # [s] of the robot's clock since the driver's first state
        wd = self.watchdog
        holding = wd.holding or bool(self.fault)
        wall_ns = time.time_ns()
        msg = pb.JointState(
            names=fr3.JOINT_NAMES,
            position=state.q.tolist(),
            velocity=state.dq.tolist(),
            effort=state.tau.tolist(),
            position_desired=np.asarray(wd.setpoint.q_d).tolist(),
            holding=holding,
            last_command_seq=wd.last_command_seq,
        )
        msg.header.seq, msg.header.stamp, msg.header.wall_ns = self.seq, stamp, wall_ns
        if command is not None and self._arrived is not None and self._arrived[0] is command:
            msg.command_state_seq = command.state_seq
            published = self._published.get(command.state_seq)
            if published is not None:
                msg.command_latency_us = (self._arrived[1] - published) / 1e3
        self._published[self.seq] = wall_ns
        self._published.pop(self.seq - 64, None)
        self._state_pub.put(msg.SerializeToString(), attachment=topics.attachment(self.seq, stamp, wall_ns))
        status = pb.RobotStatus(
            mode=joint_mode(self.config.mode),
            lockstep=False,
            holding=holding,
            hold_reason=wd.hold_reason if wd.holding else (f"robot fault: {self.fault}" if self.fault else ""),
            state=self._state(),
            wrong_mode_commands=wd.wrong_mode_commands,
            rejected_commands=wd.rejected_commands,
        )
        status.header.seq, status.header.stamp, status.header.wall_ns = self.seq, stamp, wall_ns
        self._robot_status.offer(status)

    def _serve_requests(self) -> None:
        while (query := self._requests.try_recv()) is not None:
            reply = self._handle(query)
            query.reply(query.key_expr, reply.SerializeToString())
            query.drop()

    def _handle(self, query: zenoh.Query) -> pb.Reply:
        try:
            request = parse_request(query.payload.to_bytes() if query.payload is not None else None)
        except Rejected as exc:
            self.counters["dropped_messages"] += 1
            return rejected_reply(exc)
        wd = self.watchdog
        kind = request.WhichOneof("command")
        if kind == "rearm":
            released = wd.rearm()
            return pb.Reply(ok=True, result=json.dumps({"state": self._state(), "released": released}))
        if kind == "hold":
            q = self.last.q if self.last is not None else wd.setpoint.q_d
            wd.hold(q, f"operator hold: {request.hold.reason or 'requested'}")
            return pb.Reply(ok=True, result=json.dumps({"state": self._state()}))
        if kind == "recover":
            return self._recover()
        name = command_name(request)
        return pb.Reply(ok=False, error=f"unknown command {name!r}; the driver knows rearm, hold, recover")

    def _recover(self) -> pb.Reply:
        if self.link is None:
            return pb.Reply(ok=False, error=f"not connected to the robot ({self.disconnected}): nothing to recover yet")
        if not self.fault:
            return pb.Reply(ok=True, result=json.dumps({"state": self._state(), "recovered": ""}))
        try:
            self.link.recover()
        except FciError as fault:
            return pb.Reply(ok=False, error=f"error recovery failed: {fault.reason}")
        released, self.fault = self.fault, ""
        wd = self.watchdog
        wd.rearm()  # waiting: the next good command runs the robot
        if self.last is not None:
            wd.setpoint = Setpoint.hold(self.last.q)
        self._say(f"recovered from: {released}")
        return pb.Reply(ok=True, result=json.dumps({"state": self._state(), "recovered": released}))

    # -- status -------------------------------------------------------------------------------------------------

    def _state(self) -> str:
        if self.link is None:
            return "disconnected"
        if self.fault:
            return "fault"
        return self.watchdog.state.value

    def _report(self) -> Status:
        c = self.counters
        cycles, since = self._cycles_at_report
        now = time.monotonic()
        if now > since:
            c["rate_hz"] = (c["cycles"] - cycles) / (now - since)
        self._cycles_at_report = (int(c["cycles"]), now)
        if self._round_trips:
            c["round_trip_p50_us"], c["round_trip_p99_us"] = np.percentile(self._round_trips, [50, 99]).tolist()
            self._round_trips = []
        if self._loop_us:
            c["loop_p50_us"], c["loop_p99_us"] = np.percentile(self._loop_us, [50, 99]).tolist()
            c["loop_max_us"] = max(self._loop_us)
            self._loop_us = []
        wd = self.watchdog
        c["guard_steps"] = self._velocity.bounded + self._torque.guarded
        counters = dict(
            c,
            holds=wd.holds,
            rejected_commands=wd.rejected_commands,
            wrong_mode_commands=wd.wrong_mode_commands,
            ignored_commands=wd.ignored_commands,
        )
        if self.link is None:
            message = f"disconnected from {self.config.robot_ip}: {self.disconnected}"
        elif self.fault:
            message = f"robot fault: {self.fault} (esb robot recover)"
        else:
            message = wd.status_message
        stamp = self.last.time_s - self._t0_ms / 1000 if self.last is not None and self._t0_ms is not None else 0.0
        return Status(self._state(), message, counters, stamp, self.seq)

    @staticmethod
    def _say(line: str) -> None:
        print(f"esb_franka: {line}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    try:
        config = FrankaConfig.from_args(argv)
    except ConfigError as exc:
        print(f"esb_franka: {exc}", file=sys.stderr)
        return 2
    service = Service.open(SERVICE, config.robot, config.session, config.rt_priority)
    if service is None:
        return 1
    with service:
        driver = FrankaDriver(config, service)
        print(
            f"esb_franka: robot {config.robot}, FR3 at {config.robot_ip}, mode {config.mode.value}, "
            f"libfranka real-time check {'enforced' if driver._enforce else 'ignored'}",
            flush=True,
        )
        service.enter_realtime()
        # The loop waits in libfranka's readOnce without the GIL; any other thread holding it then delays the
        # cycle by up to the switch interval (5 ms by default): a 1 kHz loop needs it far shorter.
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        driver.run(service.stop)
    return 0
