"""`esb models`: the shipped arms listed and one arm (a name or a URDF path) in detail, as text and JSON; a
description the stack cannot use (an unknown name, an unknown frame, a legged robot) is a one-line error."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from esb_robots.catalog import SHIPPED, load_arm, model_names
from esb_robots.description import DescriptionError, example_robot_data_dir
from esb_supervisor.cli import main


def esb(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def robots() -> Path:
    return example_robot_data_dir() / "robots"


def one_line_error(code: int, out: str, err: str) -> str:
    assert code == 2 and out == ""
    assert err.startswith("esb: error: ") and len(err.strip().splitlines()) == 1, err
    return err


def test_list_shows_every_shipped_arm(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = esb(capsys, "models")
    assert code == 0
    blocks = out.strip().split("\n\n")
    assert [b.split(":")[0].removesuffix(" (default)") for b in blocks] == model_names() == list(SHIPPED)
    assert blocks[0].startswith("iiwa7 (default): 7 joints joint1, joint2,")
    ur5 = blocks[model_names().index("ur5")].splitlines()
    assert ur5[0] == (
        "ur5: 6 joints shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, "
        "wrist_3_joint"
    )
    assert ur5[1:] == [
        "  end effector  tool0",
        "  camera        tool0",
        "  link frame    forearm_link",
        "  keys          esb/ur5/",
        "  scenario      paper_ur5",
        f"  source        {SHIPPED['ur5'].source}",
    ]
    assert "  keys          esb/iiwa/" in blocks[0]  # the iiwa keeps the namespace it had


def test_list_as_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = esb(capsys, "models", "--json")
    assert code == 0
    arms = json.loads(out)
    assert [a["name"] for a in arms] == model_names()
    panda = arms[model_names().index("panda")]
    assert panda == {
        "name": "panda",
        "default": False,
        "n_joints": 7,
        "joint_names": [f"panda_joint{i}" for i in range(1, 8)],
        "ee_frame": "panda_hand_tcp",
        "camera_frame": "panda_hand",
        "link_frame": "panda_link4",
        "keys": "esb/panda/",
        "default_scenario": "paper_panda",
        "source": SHIPPED["panda"].source,
    }
    assert [a["default"] for a in arms] == [True] + [False] * (len(arms) - 1)


def test_one_arm_in_detail_with_limits_in_degrees(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = esb(capsys, "models", "panda")
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == "panda: 7 controlled joints, 2 locked"
    assert "  camera        panda_hand (offset 0.06, 0, 0.04 m)" in lines
    header = next(i for i, line in enumerate(lines) if line.strip().startswith("JOINT"))
    assert "LOWER [deg]" in lines[header] and "VELOCITY [rad/s]" in lines[header] and "TORQUE [Nm]" in lines[header]
    joint4 = lines[header + 4].split()
    assert joint4[0] == "panda_joint4"
    arm = load_arm("panda")
    lower, upper, velocity, torque = (float(x) for x in joint4[1:5])
    assert lower == pytest.approx(np.degrees(arm.lower[3]), abs=0.05)
    assert upper == pytest.approx(np.degrees(arm.upper[3]), abs=0.05)
    assert (velocity, torque) == pytest.approx((arm.velocity_limits[3], arm.torque_limits[3]), abs=1e-3)
    assert lines[-1] == "  locked joints panda_finger_joint1, panda_finger_joint2 (held at 0)"

    code, out, _ = esb(capsys, "models", "panda", "--json")
    d = json.loads(out)
    assert code == 0 and d["locked_joints"] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert [j["name"] for j in d["joints"]] == d["joint_names"] == list(arm.joint_names)
    assert d["joints"][3]["lower_deg"] == pytest.approx(np.degrees(arm.lower[3]))
    assert d["joints"][3]["torque_nm"] == pytest.approx(arm.torque_limits[3])
    assert d["description"] == str(arm.description)


def test_a_user_urdf_with_its_end_effector_frame(capsys: pytest.CaptureFixture[str]) -> None:
    urdf = robots() / "ur_description" / "urdf" / "ur5_robot.urdf"
    code, out, _ = esb(capsys, "models", str(urdf), "--ee-frame", "wrist_3_link")
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == "ur5_robot: 6 controlled joints, 0 locked"
    assert "  end effector  wrist_3_link" in lines and "  camera        wrist_3_link (offset 0, 0, 0 m)" in lines
    assert "  link frame    -" in lines and "  scenario      -" in lines and "  keys          esb/ur5_robot/" in lines
    assert f"  source        {urdf.resolve()}" in lines and lines[-1] == "  locked joints none"


def test_unknown_name_lists_the_shipped_arms(capsys: pytest.CaptureFixture[str]) -> None:
    err = one_line_error(*esb(capsys, "models", "kuka"))
    assert "unknown model 'kuka'" in err and "iiwa7, panda, ur5, xarm7" in err


def test_unknown_ee_frame_lists_the_frames(capsys: pytest.CaptureFixture[str]) -> None:
    urdf = robots() / "ur_description" / "urdf" / "ur5_robot.urdf"
    err = one_line_error(*esb(capsys, "models", str(urdf), "--ee-frame", "gripper"))
    assert "'gripper' is not a frame of ur5_robot.urdf" in err
    assert "tool0" in err and "forearm_link" in err
    err = one_line_error(*esb(capsys, "models", str(urdf)))  # a path needs --ee-frame: the frames there are
    assert "--ee-frame" in err and "tool0" in err


def test_frames_without_a_model_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    err = one_line_error(*esb(capsys, "models", "--ee-frame", "tool0"))
    assert "need a MODEL" in err


@pytest.mark.parametrize(
    "relative, foot",
    [("solo_description/robots/solo12.urdf", "FL_FOOT"), ("anymal_b_simple_description/robots/anymal.urdf", "LF_FOOT")],
)
def test_a_quadruped_is_refused_as_a_floating_base_robot(
    capsys: pytest.CaptureFixture[str], relative: str, foot: str
) -> None:
    """pinocchio reads these URDFs with a fixed base (no free-flyer joint): what refuses them is the check for
    a second limb beside the chain to the foot."""
    urdf = robots() / relative
    with pytest.raises(DescriptionError, match="legged or humanoid robot \\(floating base\\)"):
        load_arm(urdf, ee_frame=foot)
    err = one_line_error(*esb(capsys, "models", str(urdf), "--ee-frame", foot))
    assert "limbs on its base" in err and "floating base" in err and "not an arm" in err
