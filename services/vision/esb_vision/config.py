"""Configuration of the vision service: its robot's section of the system file (esb_config.models.
VisionSettings, where every default is defined), under command-line flags for standalone use."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

from esb_config.load import SystemFileError
from esb_config.models import VisionSettings
from esb_config.service import add_config_argument, check_flags, settings_for
from esb_runtime.clock import Clock, clock_for
from esb_runtime.service import STATUS_PERIOD_S
from esb_runtime.session import SessionConfig, add_connection_arguments, session_config
from esb_runtime.topics import DEFAULT_ROBOT
from esb_vision.detector import Backend

SERVICE = "vision"
_D = VisionSettings()  # the system's defaults


@dataclass
class VisionConfig:
    robot: str = DEFAULT_ROBOT
    tag_id: int = _D.tag_id
    tag_size: float = _D.tag_size  # edge of the outer black square [m]
    max_rate_hz: float = _D.max_rate  # newer frames arriving faster are skipped (and counted)
    backend: Backend = Backend.ARUCO  # the default of VisionSettings.backend
    lockstep: bool = False  # every frame processed, in order, however fast they come (no max_rate)
    status_period_s: float = STATUS_PERIOD_S  # [s] between ServiceStatus reports
    session: SessionConfig = field(default_factory=SessionConfig.from_network)

    @property
    def clock(self) -> Clock:
        """The clock vision runs on (esb_runtime.clock); it waits for no peer, so no timeout."""
        return clock_for(self.lockstep, timeout_s=0.0)

    @classmethod
    def from_args(cls, argv: list[str] | None = None) -> VisionConfig:
        """The robot's section of the system file (--config), each flag over its value; exits on bad values."""
        parser = argparse.ArgumentParser(
            prog="python -m esb_vision",
            description="Detects the AprilTag in the wrist camera images and publishes esb.TagDetection. "
            "Settings come from the system file (--config).",
        )
        try:
            found = settings_for(argv)
        except SystemFileError as exc:
            parser.error(str(exc))
        v = found.robot.vision
        add_config_argument(parser)
        parser.add_argument("--robot", default=found.robot.name, help="robot name in the Zenoh keys (%(default)s)")
        parser.add_argument("--tag-id", type=int, default=v.tag_id, help="tag36h11 id (default %(default)s)")
        parser.add_argument("--tag-size", type=float, default=v.tag_size, help="tag edge [m] (default %(default)s)")
        parser.add_argument("--max-rate", type=float, default=v.max_rate, help="most frames per second (%(default)s)")
        parser.add_argument(
            "--backend", choices=[b.value for b in Backend], default=v.backend, help="tag detector (%(default)s)"
        )
        parser.add_argument(
            "--lockstep",
            action=argparse.BooleanOptionalAction,
            default=found.system.run.lockstep,
            help="the simulator runs in lockstep: process every frame, in order, without --max-rate (the "
            "controller waits for each frame's detection)",
        )
        add_connection_arguments(parser)
        args = parser.parse_args(argv)
        try:
            settings = check_flags(
                VisionSettings,
                dict(tag_id=args.tag_id, tag_size=args.tag_size, max_rate=args.max_rate, backend=args.backend),
            )
        except SystemFileError as exc:
            parser.error(str(exc))
        return cls(
            robot=args.robot,
            tag_id=settings.tag_id,
            tag_size=settings.tag_size,
            max_rate_hz=settings.max_rate,
            backend=Backend(settings.backend),
            lockstep=args.lockstep,
            session=session_config(args, found.system.network, lockstep=args.lockstep),
        )
