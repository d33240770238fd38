"""The driver's settings: its robot's section of the system file (`--config`, `driver: franka`, `franka:`), each
flag over its value; ConfigError says which one is wrong, on one line."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

from esb_config.load import SystemFileError
from esb_config.models import FrankaSettings, SimulatorSettings
from esb_config.service import add_config_argument, check_flags, settings_for
from esb_runtime import realtime
from esb_runtime.modes import Mode, parse_mode
from esb_runtime.session import SessionConfig, add_connection_arguments, session_config

FR3 = "fr3"  # the model (and, by default, the key namespace) this driver drives
_FRANKA, _SIM = FrankaSettings(), SimulatorSettings()  # the system's defaults (esb_config.models)


class ConfigError(ValueError):
    """A flag or system file value that cannot be used; the message says which and why."""


@dataclass
class FrankaConfig:
    """robot_ip: the FR3's (or franka-sim's) address; robot: the key namespace esb/ROBOT/...; mode: the joint
    interface (velocity or torque); watchdog_cycles: hold after this many 3 ms cycles without a fresh command;
    realtime: libfranka's real-time check, "enforce" (a real-time kernel is required), "ignore", or "auto"
    (ignore for a loopback address, franka-sim; enforce otherwise); speed_fraction: no joint is commanded
    faster than this fraction of its speed limit (the joint guard's, esb_franka.motion); rt_priority: SCHED_FIFO
    priority of the loop (0: normal scheduling)."""

    robot_ip: str
    robot: str = FR3
    mode: Mode = Mode.VELOCITY
    watchdog_cycles: int = _SIM.watchdog_cycles
    realtime: str = _FRANKA.realtime
    speed_fraction: float = _FRANKA.speed_fraction  # the joint guard's bound (first runs: 0.1)
    rt_priority: int = 0
    session: SessionConfig = field(default_factory=SessionConfig.from_network)

    @classmethod
    def from_args(cls, argv: list[str] | None = None) -> FrankaConfig:
        """The robot's section of the system file (--config: robots[].franka, .mode, .simulator.watchdog_cycles,
        run.rt_priority, network), each flag over its value; ConfigError."""
        try:
            found = settings_for(argv)
        except SystemFileError as exc:
            raise ConfigError(str(exc)) from None
        robot, system = found.robot, found.system
        franka = robot.franka
        rt = (system.run.rt_priority or 0) if found.from_file else 0
        p = argparse.ArgumentParser(prog="python -m esb_franka", description="The Franka FR3 driver over Zenoh")
        add_config_argument(p)
        p.add_argument("--robot-ip", default=franka.ip, help="the FR3's address (robots[].franka.ip)")
        p.add_argument(
            "--robot", default=robot.name if robot.model == FR3 else FR3, help="the key namespace esb/ROBOT/..."
        )
        p.add_argument("--mode", default=robot.mode, help="velocity or torque (robots[].mode)")
        p.add_argument(
            "--watchdog-cycles",
            type=int,
            default=robot.simulator.watchdog_cycles,
            help="hold after this many cycles without a fresh command (robots[].simulator.watchdog_cycles)",
        )
        p.add_argument("--realtime", default=franka.realtime, help="auto, enforce or ignore (robots[].franka.realtime)")
        p.add_argument(
            "--speed-fraction",
            type=float,
            default=franka.speed_fraction,
            help="the fastest a joint is commanded, a fraction of its limit, in (0, 0.9] "
            "(robots[].franka.speed_fraction)",
        )
        realtime.add_priority_flag(p, default=rt + 1 if rt else 0)  # one above the controller, as the simulator
        add_connection_arguments(p)
        a = p.parse_args(argv)
        if not a.robot_ip:
            raise ConfigError(
                "no robot address: give --robot-ip IP (or robots[].franka.ip in the system file); franka-sim: 127.0.0.1"
            )
        try:
            mode = parse_mode(a.mode)
        except ValueError as exc:
            raise ConfigError(f"--mode: {exc}") from None
        try:
            settings = check_flags(
                FrankaSettings,
                dict(ip=a.robot_ip, realtime=a.realtime, speed_fraction=a.speed_fraction),
                {"ip": "--robot-ip"},
            )
            watchdog = check_flags(SimulatorSettings, dict(watchdog_cycles=a.watchdog_cycles))
        except SystemFileError as exc:
            raise ConfigError(str(exc).replace("\n", "; ")) from None
        return cls(
            robot_ip=a.robot_ip,
            robot=a.robot,
            mode=mode,
            watchdog_cycles=watchdog.watchdog_cycles,
            realtime=settings.realtime,
            speed_fraction=settings.speed_fraction,
            rt_priority=a.rt_priority,
            session=session_config(a, system.network),
        )
