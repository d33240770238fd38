"""The driver's settings, from its flags and environment (the flag wins); ConfigError says which one is wrong."""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass, field

from esb_robots.catalog import robot_key_from_env
from esb_runtime import realtime
from esb_runtime.modes import MODE_ENV, Mode, parse_mode
from esb_runtime.session import SessionConfig, parse_endpoints
from esb_simulator.watchdog import DEFAULT_TIMEOUT_CYCLES

ROBOT_IP_ENV = "ESB_ROBOT_IP"
REALTIME_ENV = "ESB_FRANKA_REALTIME"
REALTIME_CHOICES = ("auto", "enforce", "ignore")
SPEED_ENV = "ESB_FRANKA_SPEED_FRACTION"


class ConfigError(ValueError):
    """A flag or environment value that cannot be used; the message says which and why."""


@dataclass
class FrankaConfig:
    """robot_ip: the FR3's (or franka-sim's) address; robot: the key namespace esb/ROBOT/...; mode: the joint
    interface (velocity or torque); watchdog_cycles: hold after this many 3 ms cycles without a fresh command;
    realtime: libfranka's real-time check, "enforce" (a real-time kernel is required), "ignore", or "auto"
    (ignore for a loopback address, franka-sim; enforce otherwise); speed_fraction: no joint is commanded
    faster than this fraction of its speed limit (the joint guard's, esb_franka.motion); rt_priority: SCHED_FIFO
    priority of the loop (0: normal scheduling)."""

    robot_ip: str
    robot: str = "fr3"
    mode: Mode = Mode.VELOCITY
    watchdog_cycles: int = DEFAULT_TIMEOUT_CYCLES
    realtime: str = "auto"
    speed_fraction: float = 0.9  # the joint guard's bound, a fraction of each joint's speed limit (first runs: 0.1)
    rt_priority: int = 0
    session: SessionConfig = field(default_factory=SessionConfig.from_env)

    @classmethod
    def from_args(cls, argv: list[str] | None = None) -> FrankaConfig:
        env = os.environ
        p = argparse.ArgumentParser(prog="python -m esb_franka", description="The Franka FR3 driver over Zenoh")
        p.add_argument("--robot-ip", default=env.get(ROBOT_IP_ENV), help=f"the FR3's address [{ROBOT_IP_ENV}]")
        p.add_argument("--robot", default=robot_key_from_env({**env, "ESB_MODEL": env.get("ESB_MODEL") or "fr3"}))
        p.add_argument("--mode", default=env.get(MODE_ENV) or Mode.VELOCITY.value, help="velocity or torque")
        p.add_argument("--watchdog-cycles", type=int, default=int(env.get("ESB_SIM_WATCHDOG_CYCLES", "5")))
        p.add_argument("--realtime", choices=REALTIME_CHOICES, default=env.get(REALTIME_ENV) or "auto")
        p.add_argument("--speed-fraction", type=float, default=float(env.get(SPEED_ENV) or 0.9))
        realtime.add_priority_flag(p)
        p.add_argument("--connect", action="append", metavar="ENDPOINT", help="Zenoh endpoint(s) to connect to")
        p.add_argument("--listen", action="append", metavar="ENDPOINT", help="Zenoh endpoint(s) to listen on")
        a = p.parse_args(argv)
        if not a.robot_ip:
            raise ConfigError(f"no robot address: give --robot-ip IP (or {ROBOT_IP_ENV}); franka-sim: 127.0.0.1")
        try:
            mode = parse_mode(a.mode)
        except ValueError as exc:
            raise ConfigError(f"--mode: {exc}") from None
        if a.watchdog_cycles < 1:
            raise ConfigError(f"--watchdog-cycles {a.watchdog_cycles}: must be at least 1")
        if not 0.0 < a.speed_fraction <= 0.9:
            raise ConfigError(f"--speed-fraction {a.speed_fraction:g} ({SPEED_ENV}): must be in (0, 0.9]")
        if a.realtime not in REALTIME_CHOICES:
            raise ConfigError(f"{REALTIME_ENV}={a.realtime!r}: use one of {', '.join(REALTIME_CHOICES)}")
        return cls(
            robot_ip=a.robot_ip,
            robot=a.robot,
            mode=mode,
            watchdog_cycles=a.watchdog_cycles,
            realtime=a.realtime,
            speed_fraction=a.speed_fraction,
            rt_priority=a.rt_priority,
            session=SessionConfig.from_env(connect=parse_endpoints(a.connect), listen=parse_endpoints(a.listen)),
        )
