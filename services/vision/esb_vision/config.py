"""Configuration of the vision service: command-line flags over environment over defaults."""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass, field

from esb_robots.catalog import robot_key_from_env
from esb_robots.scene import TAG_ID, TAG_SIZE_M
from esb_runtime.service import STATUS_PERIOD_S
from esb_runtime.session import SessionConfig, positive_float
from esb_runtime.topics import DEFAULT_ROBOT
from esb_vision.detector import Backend

SERVICE = "vision"


@dataclass
class VisionConfig:
    robot: str = DEFAULT_ROBOT
    tag_id: int = TAG_ID
    tag_size: float = TAG_SIZE_M  # edge of the outer black square [m]
    max_rate_hz: float = 30.0  # newer frames arriving faster are skipped (and counted)
    backend: Backend = Backend.ARUCO
    lockstep: bool = False  # every frame processed, in order, however fast they come (no max_rate)
    status_period_s: float = STATUS_PERIOD_S  # [s] between ServiceStatus reports
    session: SessionConfig = field(default_factory=SessionConfig.from_env)

    @classmethod
    def from_args(cls, argv: list[str] | None = None) -> VisionConfig:
        parser = argparse.ArgumentParser(
            prog="python -m esb_vision",
            description="Detects the AprilTag in the wrist camera images and publishes esb.TagDetection. "
            "Zenoh endpoints come from ESB_ZENOH_CONNECT / ESB_ZENOH_LISTEN / ESB_ZENOH_CONFIG.",
        )
        parser.add_argument(
            "--robot",
            default=robot_key_from_env(),
            help="robot name in the Zenoh keys (env ESB_ROBOT, default: ESB_MODEL's key, %(default)s)",
        )
        parser.add_argument("--tag-id", type=int, default=TAG_ID, help="tag36h11 id (default %(default)s)")
        parser.add_argument(
            "--tag-size",
            type=positive_float,
            default=TAG_SIZE_M,
            help="edge of the tag's outer black square [m] (default %(default)s)",
        )
        parser.add_argument(
            "--max-rate",
            type=positive_float,
            default=cls.max_rate_hz,
            help="most frames processed per second (default %(default)s)",
        )
        parser.add_argument(
            "--backend",
            choices=[b.value for b in Backend],
            default=Backend.ARUCO.value,
            help="tag detector (default %(default)s)",
        )
        parser.add_argument(
            "--lockstep",
            action="store_true",
            default=os.environ.get("ESB_SIM_LOCKSTEP", "0") == "1",
            help="the simulator runs in lockstep: process every frame, in order, without --max-rate (the "
            "controller waits for each frame's detection) (env ESB_SIM_LOCKSTEP=1)",
        )
        args = parser.parse_args(argv)
        return cls(
            robot=args.robot,
            tag_id=args.tag_id,
            tag_size=args.tag_size,
            max_rate_hz=args.max_rate,
            backend=Backend(args.backend),
            lockstep=args.lockstep,
        )
