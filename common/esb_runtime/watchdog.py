"""The simulator side of the joint command contract, as one state machine (after Drake's iiwa driver).

Every esb.JointCommand names ``state_seq``, the esb.JointState it answers. Once per 3 ms cycle the
simulator calls :meth:`Watchdog.step` with the seq of the latest published state, the measured q and
the command received since the last cycle (or None); it returns the setpoint (u, q_d) to track.

Every command first passes the robot's check (esb_runtime.command_check): fresh (it answers one of
the last N states, none newer, none older than the command in force), and unless it asks to hold, 7
finite entries each, q_d within the position limits and u within the velocity limits. A command that
fails is *rejected*: counted (``rejected_commands``), its reason kept (``last_rejection``), and dropped;
it changes nothing, the command in force stays in force. No single message can freeze the robot: at
worst its commands stop counting as fresh and the watchdog holds, until good commands come again.

    WAITING       --good command-->                                  RUNNING
    WAITING       --N rejected commands in a row, N cycles from the first-->  HOLDING (watchdog)
    WAITING/RUNNING/HOLDING --fresh hold request (hold = true)-->    HOLDING (requested)
    RUNNING       --N cycles since the state the last good command answered--> HOLDING (watchdog)
    HOLDING       --good command-->                                  RUNNING
    any           --operator hold (simulator/request "hold")-->      OPERATOR_HOLD
    HOLDING/OPERATOR_HOLD --rearm() (simulator/request "rearm")-->   WAITING

A *good* command is one that passes the check and does not ask to hold.

* WAITING: no command taken yet (start, or after a re-arm); holds the start / held position, and is not
  a fault (no timeout: a controller may take its time to come up). A controller that answers but whose every
  command is rejected for N cycles (too far away: each answers a state more than N cycles old) is a fault: it
  holds, with the reason, so that the run says why the robot does not move (docs/fleet.md, a link's delay).
* RUNNING: tracks the last good command, for fewer than N cycles after the state it answered (N cycles
  later, N x 3 ms without a fresh command, it holds); rejected commands are dropped meanwhile.
* HOLDING: u = 0, q_d = q measured when the hold engaged. It clears itself: the next good command takes
  over (a hold caused by missing, late or rejected commands ends when fresh good ones come; a hold the
  controller asked for, e.g. because its inputs are NaN, lasts while it keeps asking and ends with its
  first good command). Hold requests renew it; rejected commands are dropped.
* OPERATOR_HOLD: u = 0, q_d = q when the hold engaged (or the hold already in force). Latched: commands
  are ignored (``ignored_commands``) and only an operator's re-arm leaves it; the next good command then
  takes over. It is the one hold that needs a person, because it is the one a person asked for.

``holding`` is true in HOLDING and OPERATOR_HOLD. N defaults to 5 cycles (15 ms). A re-arm in WAITING or
RUNNING changes nothing.

The robot runs in one mode (esb_runtime.modes): velocity (the setpoint is u, q_d for eq. 55) or torque (the
setpoint carries the client's torque, applied on top of gravity compensation). A motion command of the other
mode is a configuration error, not a glitch: it is refused, counted (``wrong_mode_commands``, also in
``rejected_commands``) and the robot holds at once (HOLDING, with the reason), until a command of its mode
comes. Every hold is the same in both modes: eq. 55 with u = 0 and q_d the held q, a damped joint impedance
(k_q 36 Nm/rad, k_u 100 Nm s/rad) on top of gravity compensation.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from esb_runtime.command_check import IIWA7_LIMITS, CommandLimits, command_problem
from esb_runtime.modes import Mode, command_mode
from esb_runtime.msgs import esb_pb2 as pb

DEFAULT_TIMEOUT_CYCLES = 5


class WatchdogState(Enum):
    """The watchdog's states (see the module docstring); the value is what ServiceStatus.state shows."""

    WAITING = "waiting"
    RUNNING = "running"
    HOLDING = "holding"
    OPERATOR_HOLD = "operator_hold"


@dataclass(frozen=True)
class Setpoint:
    """What the joint interface tracks: u, joint velocity [rad/s], and q_d, joint position [rad] (eq. 55); or
    in torque mode torque, the client's joint torque [Nm] on top of gravity compensation (u, q_d unused)."""

    u: np.ndarray  # joint velocity [rad/s]
    q_d: np.ndarray  # joint position [rad]
    torque: np.ndarray | None = None  # [Nm], torque mode

    @classmethod
    def hold(cls, q: np.ndarray) -> Setpoint:
        """Stand still at q [rad]: u = 0, q_d = q."""
        return cls(np.zeros_like(q), np.array(q, dtype=float))


class Watchdog:
    """The command contract's state machine (module docstring); q_start [rad] is held until a command comes,
    timeout_cycles is N, limits are the robot's command bounds."""

    def __init__(
        self,
        q_start: np.ndarray,
        timeout_cycles: int = DEFAULT_TIMEOUT_CYCLES,
        limits: CommandLimits = IIWA7_LIMITS,
        mode: Mode = Mode.VELOCITY,
    ) -> None:
        if timeout_cycles < 1:
            raise ValueError(f"watchdog timeout must be at least 1 cycle, got {timeout_cycles}")
        self.timeout_cycles = timeout_cycles
        self.limits = limits
        self.mode = mode
        self.wrong_mode_commands = 0  # motion commands of the other mode: refused, and the robot held
        self.state = WatchdogState.WAITING
        self.hold_reason = ""
        self.setpoint = Setpoint.hold(q_start)
        self.last_command_seq = 0  # header.seq of the last command taken
        self.holds = 0  # holds engaged (any kind)
        self.rejected_commands = 0  # commands that failed the check, dropped
        self.ignored_commands = 0  # commands that arrived during an operator hold
        self.last_rejection = ""  # why the last rejected command was rejected
        self._last_fresh_cycle = 0  # state_seq of the last command taken
        self._rejected_since_taken = 0
        self._first_rejected_cycle = 0  # WAITING: the cycle of the first of the rejected commands in a row

    @property
    def holding(self) -> bool:
        """True in either hold (u = 0, q_d held)."""
        return self.state in (WatchdogState.HOLDING, WatchdogState.OPERATOR_HOLD)

    @property
    def status_message(self) -> str:
        """For ServiceStatus.message: the hold's reason, or else why the last rejected command was rejected."""
        if self.hold_reason or not self.last_rejection:
            return self.hold_reason
        return f"{self.rejected_commands} command(s) rejected, the last: {self.last_rejection}"

    def step(self, cycle: int, q: np.ndarray, command: pb.JointCommand | None) -> Setpoint:
        """One cycle: cycle is the seq of the latest published JointState, q the measured joint position [rad],
        command the newest one received since the last step (or None). Returns the setpoint to track."""
        if command is not None:
            self._take(cycle, q, command)
        # WAITING: a controller answering, each of its commands rejected (as many as cycles, a stray one apart)
        refused = self._rejected_since_taken >= self.timeout_cycles
        if (
            self.state is WatchdogState.WAITING
            and refused
            and cycle - self._first_rejected_cycle >= self.timeout_cycles
        ):
            reason = f"{self._rejected_since_taken} commands, all rejected, the last: {self.last_rejection}"
            self._hold(q, WatchdogState.HOLDING, reason)
        elif self.state is WatchdogState.RUNNING and cycle - self._last_fresh_cycle >= self.timeout_cycles:
            reason = f"no fresh command for {self.timeout_cycles} cycles"
            if self._rejected_since_taken:
                reason += f" ({self._rejected_since_taken} rejected, the last: {self.last_rejection})"
            self._hold(q, WatchdogState.HOLDING, reason)
        return self.setpoint

    def rearm(self) -> str:
        """Leave either hold for WAITING (the held position stays until a good command); returns the reason
        of the hold released, "" when there was none (nothing changes then)."""
        if not self.holding:
            return ""
        released = self.hold_reason
        self.state = WatchdogState.WAITING
        self.hold_reason = ""
        self._rejected_since_taken = 0  # a fresh wait: the commands rejected before it do not count
        return released

    def hold(self, q: np.ndarray, reason: str) -> None:
        """The operator's hold at the measured q [rad] (or the hold in force): latched until rearm()."""
        self._hold(q, WatchdogState.OPERATOR_HOLD, reason)

    def _take(self, cycle: int, q: np.ndarray, command: pb.JointCommand) -> None:
        if self.state is WatchdogState.OPERATOR_HOLD:
            self.ignored_commands += 1
            return
        torque = self.mode is Mode.TORQUE
        carried = command_mode(command)
        # checked by the rules of the mode it carries: a fresh, well-formed command of the other mode is the
        # configuration error; a stale or malformed one is only rejected
        problem = command_problem(
            command, cycle, self.timeout_cycles, self._last_fresh_cycle, self.limits, carried is Mode.TORQUE
        )
        if carried is None and not command.hold:
            problem = problem or "command carries neither a velocity nor a torque command (only a hold may)"
        elif problem is None and not command.hold and carried is not None and carried is not self.mode:
            self.wrong_mode_commands += 1
            problem = (
                f"command in {carried.value} mode refused: the robot runs in "
                f"{self.mode.value} mode (start the controller with the same mode: esb up --mode, robots[].mode)"
            )
            self._hold(q, WatchdogState.HOLDING, problem)
        if problem is not None:
            self.rejected_commands += 1
            if not self._rejected_since_taken:
                self._first_rejected_cycle = cycle
            self._rejected_since_taken += 1
            self.last_rejection = problem
            return
        self.last_command_seq = command.header.seq
        self._last_fresh_cycle = command.state_seq
        self._rejected_since_taken = 0
        if command.hold:
            self._hold(q, WatchdogState.HOLDING, f"controller asked to hold: {command.reason or 'no reason given'}")
            return
        self.state = WatchdogState.RUNNING
        self.hold_reason = ""
        # [*field]: numpy reads a protobuf repeated field through its array protocol, several times slower
        if torque:
            self.setpoint = Setpoint(
                np.zeros_like(q), np.array(q, dtype=float), np.array([*command.torque.tau], dtype=float)
            )
        else:
            self.setpoint = Setpoint(
                np.array([*command.velocity.u], dtype=float), np.array([*command.velocity.q_d], dtype=float)
            )

    def _hold(self, q: np.ndarray, state: WatchdogState, reason: str) -> None:
        if not self.holding:  # a hold in force keeps its position: the robot is already on it
            self.setpoint = Setpoint.hold(q)
            self.holds += 1
        self.state = state
        self.hold_reason = reason
