"""The recorder's command line: `python -m esb_recorder` and `esb record` take the same arguments."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from esb_config.load import SystemFileError
from esb_config.service import add_config_argument, settings_named
from esb_runtime import images
from esb_runtime.session import add_connection_arguments

if TYPE_CHECKING:
    from esb_recorder.recorder import RecorderConfig


class RecorderError(Exception):
    """A start-up problem the user can fix (an existing file, a missing attachment); the message says which."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--log", metavar="FILE.mcap", type=Path, help="file to write (must not exist)")
    where.add_argument("--dir", metavar="DIR", type=Path, help="directory for a time-stamped file (default: logs/)")
    add_config_argument(parser)
    parser.add_argument("--robot", help="robot name for the status keys (default: the system file's robot)")
    add_connection_arguments(parser, listen=False)
    parser.add_argument(
        "--keys",
        metavar="KEYEXPR",
        default="esb/**",
        help="the key expression recorded (default: %(default)s, every robot's; `esb up` gives each robot's "
        "recorder its own robot's, esb/<robot>/**)",
    )
    parser.add_argument(
        "--config-json",
        metavar="FILE",
        type=Path,
        action="append",
        default=[],
        help="JSON object stored as MCAP metadata named after the file (repeatable)",
    )
    parser.add_argument(
        "--attach",
        metavar="FILE",
        type=Path,
        action="append",
        default=[],
        help="file stored as an MCAP attachment, e.g. scenario, tasks, MJCF (repeatable)",
    )
    parser.add_argument(
        "--foxglove",
        metavar="PORT",
        type=int,
        nargs="?",
        const=-1,
        help="also serve the channels live to Foxglove on this WebSocket port (default: recorder.foxglove_port, "
        "8765; the system file's recorder.foxglove turns it on too)",
    )
    images.add_arguments(parser)
    parser.add_argument(
        "--camera-video",
        action="store_true",
        default=None,
        help="also store the camera as H.264 video (foxglove.CompressedVideo on camera/video, beside the images; "
        "needs PyAV) (default: the system file's recorder.camera_video)",
    )


def run(args: argparse.Namespace) -> int:
    """Record until asked to stop; 2 with the reason on stderr for a start-up problem."""
    try:
        return _record(args)
    except RecorderError as exc:
        print(f"esb record: error: {exc}", file=sys.stderr)
        return 2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m esb_recorder", description="record every esb/** sample to MCAP")
    add_arguments(parser)
    return run(parser.parse_args(argv))


def _read_json_object(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise RecorderError(f"--config-json {path}: no such file") from exc
    except (OSError, ValueError) as exc:
        raise RecorderError(f"--config-json {path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise RecorderError(f"--config-json {path}: expected a JSON object, got {type(data).__name__}")
    return data


def recorder_config(args: argparse.Namespace) -> RecorderConfig:
    """The recorder's configuration: its flags over the system file's recorder section and robot (--config);
    RecorderError for a value that cannot be used."""
    from esb_recorder.recorder import RecorderConfig, default_log_path
    from esb_runtime.session import session_config

    try:
        found = settings_named(args.config, args.robot)
    except SystemFileError as exc:
        raise RecorderError(str(exc).replace("\n", "; ")) from None
    settings, robot = found.system.recorder, found.robot
    path = args.log or settings.log or default_log_path(args.dir or Path("logs"), str(robot.name))
    if path.exists():
        raise RecorderError(f"{path} already exists; choose another --log file")
    for attached in args.attach:
        if not attached.is_file():
            raise RecorderError(f"--attach {attached}: no such file")
    try:
        image_storage = images.from_arguments(args, settings)
    except ValueError as exc:
        raise RecorderError(str(exc)) from exc
    video = settings.camera_video if args.camera_video is None else args.camera_video
    if video:
        from esb_recorder.camera_video import VideoUnavailableError, check_available

        try:
            check_available()
        except VideoUnavailableError as exc:
            raise RecorderError(str(exc)) from None
    foxglove = args.foxglove if args.foxglove is not None else (-1 if settings.foxglove else None)
    return RecorderConfig(
        path=path,
        robot=str(robot.name),
        key_expr=args.keys,
        session=session_config(args, found.system.network, lockstep=found.system.run.lockstep),
        config_json={p.stem: _read_json_object(p) for p in args.config_json},
        attachments=list(args.attach),
        command_line=list(sys.argv),
        foxglove_port=settings.foxglove_port if foxglove == -1 else foxglove,
        foxglove_host=settings.foxglove_host,
        images=image_storage,
        model=robot.model,
        ee_frame=robot.ee_frame,
        camera_frame=robot.camera_frame,
        camera_video=video,
    )


def _record(args: argparse.Namespace) -> int:
    from esb_recorder.recorder import SERVICE, Recorder
    from esb_runtime.service import Service

    config = recorder_config(args)
    path = config.path
    service = Service.open(SERVICE, config.robot, config.session, announce=False)  # alive once subscribed (run)
    if service is None:
        return 1
    with service:
        try:
            recorder = Recorder(config)
        except OSError as exc:
            raise RecorderError(f"cannot create {path}: {exc.strerror or exc}") from exc
        print(f"recording {config.key_expr} to {path} (Ctrl-C to stop)", file=sys.stderr, flush=True)
        try:
            counters = recorder.run(service)
        except RuntimeError as exc:
            raise RecorderError(str(exc)) from exc
    print(
        f"wrote {path}: {int(counters['messages'])} messages, {int(counters['bytes'])} bytes, "
        f"{int(counters['unknown_keys'])} unknown keys",
        file=sys.stderr,
    )
    return 0
