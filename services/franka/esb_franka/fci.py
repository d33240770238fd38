"""The driver's one door to the robot: libfranka (pylibfranka, Franka's Python bindings) behind a few calls, and
its errors as one exception, :class:`FciError`, whose ``kind`` says what the driver does next.

* ``reflex``: a ControlException (a reflex, a limit violation, ``communication_constraints_violation``): the
  robot stopped the motion; the driver holds, reports it and waits for `esb robot recover`;
* ``network``: a NetworkException (the connection is lost or refused): the driver reports it and reconnects;
* ``refused``: anything else libfranka refuses (a CommandException, an invalid operation, no real-time kernel
  with RealtimeConfig.kEnforce): reported like a reflex.

pylibfranka is imported here only, on first use: the rest of esb-stack does not need it (the `franka` extra).
"""

from __future__ import annotations

import ipaddress
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from esb_runtime.modes import Mode

INSTALL_HINT = 'pip install "esb-stack[franka]" (or bash scripts/setup-franka-sim.sh)'


class FciError(Exception):
    """A libfranka error, as the driver acts on it: kind is "reflex", "network" or "refused"."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind
        self.reason = reason


def _pylibfranka() -> Any:
    try:
        import pylibfranka
    except ImportError as exc:
        raise FciError("refused", f"pylibfranka is not installed ({exc}): {INSTALL_HINT}") from None
    return pylibfranka


@contextmanager
def _translated() -> Iterator[None]:
    """libfranka's exceptions as FciError (module docstring)."""
    franka = _pylibfranka()
    try:
        yield
    except franka.ControlException as exc:
        raise FciError("reflex", str(exc)) from None
    except franka.NetworkException as exc:
        raise FciError("network", str(exc)) from None
    except (franka.CommandException, franka.InvalidOperationException, franka.RealtimeException) as exc:
        raise FciError("refused", str(exc)) from None
    except franka.FrankaException as exc:
        raise FciError("refused", str(exc)) from None


def is_loopback(ip: str) -> bool:
    """True for an address of 127.0.0.0/8 or ::1 (franka-sim on this machine); False for a name or another."""
    try:
        return ipaddress.ip_address(ip).is_loopback
    except ValueError:
        return False


@dataclass
class Measured:
    """One robot state as the driver uses it: q [rad], dq [rad/s], tau_J [Nm] measured, the robot's clock [s],
    libfranka's control_command_success_rate (0..1) and the state itself (for the model)."""

    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    time_s: float
    success_rate: float
    raw: Any


def _measured(state: Any) -> Measured:
    return Measured(
        np.array(state.q, float),
        np.array(state.dq, float),
        np.array(state.tau_J, float),
        float(state.time.to_sec()),
        float(state.control_command_success_rate),
        state,
    )


class FciLink:
    """A connection to one robot (or franka-sim) at `ip`; `enforce_realtime`: libfranka refuses to run without a
    real-time kernel (RealtimeConfig.kEnforce), as on the real robot."""

    def __init__(self, ip: str, enforce_realtime: bool) -> None:
        franka = _pylibfranka()
        config = franka.RealtimeConfig.kEnforce if enforce_realtime else franka.RealtimeConfig.kIgnore
        with _translated():
            self._robot = franka.Robot(ip, config)
            self._model: Any = None
        self._control: Any = None
        self._mode = Mode.VELOCITY

    def read(self) -> Measured:
        """The next robot state outside a motion (blocks for about a millisecond)."""
        with _translated():
            return _measured(self._robot.read_once())

    def start(self, mode: Mode) -> None:
        """Start a motion: joint velocities through libfranka's joint impedance, or torques."""
        franka = _pylibfranka()
        with _translated():
            if mode is Mode.TORQUE:
                if self._model is None:
                    self._model = self._robot.load_model()
                self._control = self._robot.start_torque_control()
            else:
                self._control = self._robot.start_joint_velocity_control(franka.ControllerMode.JointImpedance)
        self._mode = mode

    def read_control(self) -> tuple[Measured, float]:
        """The next state in a motion and the time since the previous one [s] (1 ms, more where cycles were
        lost)."""
        with _translated():
            state, period = self._control.readOnce()
            return _measured(state), float(period.to_sec())

    def write(self, values: np.ndarray, finished: bool = False) -> None:
        """This millisecond's command: joint velocities [rad/s] or torques [Nm], in the motion's mode;
        finished ends the motion (libfranka wants the velocity at zero by then)."""
        franka = _pylibfranka()
        kind = franka.Torques if self._mode is Mode.TORQUE else franka.JointVelocities
        command = kind(values.tolist())
        command.motion_finished = finished
        with _translated():
            self._control.writeOnce(command)

    def dynamics(self, state: Measured) -> tuple[np.ndarray, np.ndarray]:
        """M(q) [kg m^2] and the Coriolis torques C(q, dq) dq [Nm] from libfranka's model (torque mode)."""
        with _translated():
            mass = np.array(self._model.mass(state.raw), float).reshape(7, 7)
            return mass, np.array(self._model.coriolis(state.raw), float)

    def recover(self) -> None:
        """libfranka's automatic error recovery (after a reflex)."""
        self._control = None
        with _translated():
            self._robot.automatic_error_recovery()

    def stop(self) -> None:
        """End any motion (the robot holds with its brakes open); errors here are of no further use."""
        self._control = None
        try:
            with _translated():
                self._robot.stop()
        except FciError:
            pass
