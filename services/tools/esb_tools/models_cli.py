"""`esb models`: the arms esb-stack ships and what the stack makes of each (esb_robots.catalog).

`esb models` lists the shipped arms: their controlled joints, the description's end-effector, camera and
intermediate link frames, their Zenoh key namespace esb/<robot_key>/, their default scenario and where
the description comes from. `esb models NAME_OR_PATH` shows one arm in detail, with each joint's limits
(position [deg], velocity [rad/s], torque [Nm]) and the joints held locked; a user's URDF or MJCF needs
--ee-frame. `--json` prints the same as JSON. A description the stack cannot use is a one-line error
(esb_robots.description.DescriptionError's message), exit code 2.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from esb_robots.arm import Arm
from esb_robots.catalog import DEFAULT_MODEL, load_arm, model_names
from esb_robots.description import DescriptionError
from esb_runtime.commands import CliError

NONE = "-"  # a user's description has no link frame and no default scenario


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "models", help="the shipped arms, or one arm (a name or a URDF / MJCF path) with its joint limits"
    )
    p.add_argument("model", nargs="?", metavar="MODEL", help="a shipped arm's name or the path of a .urdf or .xml")
    p.add_argument(
        "--ee-frame",
        metavar="FRAME",
        help="the description's end-effector frame (needed for a path)",
    )
    p.add_argument("--camera-frame", metavar="FRAME", help="the frame the wrist camera sits at")
    p.add_argument("--json", action="store_true", help="the same as JSON")
    p.set_defaults(func=_models)


def _load(model: str, ee_frame: str | None = None, camera_frame: str | None = None) -> Arm:
    try:
        return load_arm(model, ee_frame, camera_frame)
    except DescriptionError as exc:
        raise CliError(" ".join(str(exc).split())) from exc  # one line, whatever the parser said


def summary(arm: Arm) -> dict[str, Any]:
    """What `esb models` lists of one arm."""
    return {
        "name": arm.name,
        "default": arm.name == DEFAULT_MODEL,
        "n_joints": arm.nv,
        "joint_names": list(arm.joint_names),
        "ee_frame": arm.ee_frame,
        "camera_frame": arm.camera.frame,
        "link_frame": arm.link_frame,
        "keys": f"esb/{arm.robot_key}/",
        "default_scenario": arm.default_scenario,
        "source": arm.source,
    }


def _degrees(rad: float) -> float:
    return round(float(np.degrees(rad)), 6)  # -360.0, not the -360.0000000000237 of a URDF's 2 pi in 6 digits


def detail(arm: Arm) -> dict[str, Any]:
    """`esb models MODEL`: the summary, the description file, the camera's offset and each joint's limits."""
    joints = [
        {
            "name": name,
            "lower_deg": _degrees(arm.lower[i]),
            "upper_deg": _degrees(arm.upper[i]),
            "velocity_rad_s": float(arm.velocity_limits[i]),
            "torque_nm": float(arm.torque_limits[i]),
            "start_deg": _degrees(arm.q0[i]),
        }
        for i, name in enumerate(arm.joint_names)
    ]
    return {
        **summary(arm),
        "description": str(arm.description),
        "camera_offset_m": list(arm.camera.pos),
        "joints": joints,
        "locked_joints": list(arm.locked_joints),
    }


def _fields(s: dict[str, Any]) -> list[str]:
    return [
        f"  end effector  {s['ee_frame']}",
        f"  camera        {s['camera_frame']}",
        f"  link frame    {s['link_frame'] or NONE}",
        f"  keys          {s['keys']}",
        f"  scenario      {s['default_scenario'] or NONE}",
        f"  source        {s['source']}",
    ]


def format_list(arms: list[Arm]) -> str:
    """One block per arm, a blank line between them."""
    blocks = []
    for arm in arms:
        s = summary(arm)
        mark = " (default)" if s["default"] else ""
        head = f"{s['name']}{mark}: {s['n_joints']} joints {', '.join(s['joint_names'])}"
        blocks.append("\n".join([head, *_fields(s)]))
    return "\n\n".join(blocks)


def format_detail(arm: Arm) -> str:
    """One arm: its fields, a table of its joints' limits and start angles, the locked joints."""
    d = detail(arm)
    offset = ", ".join(f"{x:g}" for x in d["camera_offset_m"])
    fields = _fields(d)
    fields[1] += f" (offset {offset} m)"
    width = max(len(j["name"]) for j in d["joints"])
    lines = [
        f"{d['name']}: {d['n_joints']} controlled joints, {len(d['locked_joints'])} locked",
        f"  description   {d['description']}",
        *fields,
        f"  {'JOINT':<{width}}  {'LOWER [deg]':>11}  {'UPPER [deg]':>11}  {'VELOCITY [rad/s]':>16}  "
        f"{'TORQUE [Nm]':>11}  {'START [deg]':>11}",
    ]
    for j in d["joints"]:
        lines.append(
            f"  {j['name']:<{width}}  {j['lower_deg']:>11.1f}  {j['upper_deg']:>11.1f}  "
            f"{j['velocity_rad_s']:>16.3f}  {j['torque_nm']:>11.1f}  {j['start_deg']:>11.1f}"
        )
    locked = ", ".join(d["locked_joints"])
    lines.append(f"  locked joints {locked + ' (held at 0)' if locked else 'none'}")
    return "\n".join(lines)


def _models(args: argparse.Namespace) -> int:
    if args.model is None:
        if args.ee_frame or args.camera_frame:
            raise CliError("--ee-frame and --camera-frame need a MODEL (a name or a description path)")
        arms = [_load(name) for name in model_names()]
        print(json.dumps([summary(a) for a in arms], indent=2) if args.json else format_list(arms))
        return 0
    arm = _load(args.model, args.ee_frame, args.camera_frame)
    print(json.dumps(detail(arm), indent=2) if args.json else format_detail(arm))
    return 0
