"""How the FR3 side starts, and how it says no: `esb up --driver franka`, `esb franka-sim`, `python -m esb_franka`
and `esb robot recover`, each bad input a one-line error with what to do."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from esb_robots import fr3
from esb_robots.catalog import load_arm


def esb(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "esb_supervisor", *args], capture_output=True, text=True, env=env, timeout=120
    )


def test_up_dry_run_puts_the_driver_in_the_simulator_s_place():
    out = esb("up", "--model", "fr3", "--driver", "franka", "--robot-ip", "127.0.0.1", "--dry-run")
    assert out.returncode == 0, out.stderr
    names = [line.split()[0] for line in out.stdout.splitlines()[1:-1]]
    assert names == ["router", "recorder", "franka", "controller"]  # no simulator, no vision
    franka = next(line for line in out.stdout.splitlines() if line.startswith("franka"))
    assert franka.endswith("-m esb_franka --config " + out.stdout.split()[1] + " --robot fr3")


def test_driver_franka_is_a_robot_field_and_resolves_without_a_camera():
    from esb_config.load import SystemFileError, parse
    from esb_config.resolve import resolve

    robot = resolve(parse({"robots": [{"model": "fr3", "driver": "franka", "franka": {"ip": "127.0.0.2"}}]})).robots[0]
    assert (robot.name, robot.franka.ip, robot.franka.realtime, robot.franka.speed_fraction) == (
        "fr3",
        "127.0.0.2",
        "auto",
        0.9,
    )
    assert not robot.camera.enabled and robot.controller.tag_source == "simulator"
    with pytest.raises(SystemFileError) as bad:
        parse({"robots": [{"driver": "franka", "franka": {"speed_fraction": 1.0}}], "run": {"lockstep": True}})
    lines = bad.value.problems
    assert any(line.startswith("robots[0].franka.speed_fraction:") for line in lines), lines


@pytest.mark.parametrize(
    "flags, says",
    [
        (["--model", "fr3", "--driver", "franka"], "robots[0].franka.ip: driver franka needs the robot's address"),
        (["--model", "panda", "--driver", "franka", "--robot-ip", "127.0.0.1"], "must be 'fr3', got 'panda'"),
        (["--model", "fr3", "--driver", "franka", "--robot-ip", "127.0.0.1", "--lockstep"], "run.lockstep: "),
        (["--model", "fr3", "--robot-ip", "127.0.0.1"], "--robot-ip is for --driver franka"),
    ],
)
def test_up_refuses_a_driver_that_does_not_fit(flags, says):
    out = esb("up", *flags, "--dry-run")
    assert out.returncode == 2 and says in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_franka_sim_serves_on_loopback_only_and_says_how_to_install_it():
    out = esb("franka-sim", "--host", "192.0.2.1")
    assert out.returncode == 2 and "loopback address only" in out.stderr, out.stderr
    missing = esb("franka-sim", "--python", "/nonexistent/python")
    assert missing.returncode == 2 and "bash scripts/setup-franka-sim.sh" in missing.stderr, missing.stderr


def test_the_driver_wants_an_address_and_a_known_mode():
    env = {k: v for k, v in os.environ.items() if k != "ESB_CONFIG"}
    for args, says in (
        (["--mode", "velocity"], "--robot-ip IP"),
        (["--robot-ip", "1.2.3.4", "--mode", "fast"], "--mode"),
        (["--robot-ip", "1.2.3.4", "--speed-fraction", "0.95"], "--speed-fraction: "),
        (["--robot-ip", "1.2.3.4", "--realtime", "sometimes"], "--realtime: "),
        (["--robot-ip", "1.2.3.4", "--watchdog-cycles", "0"], "--watchdog-cycles: "),
    ):
        out = subprocess.run([sys.executable, "-m", "esb_franka", *args], capture_output=True, text=True, env=env)
        assert out.returncode == 2 and says in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_the_driver_takes_its_section_of_the_system_file_and_flags_override_it(tmp_path):
    from esb_franka.config import FrankaConfig

    path = tmp_path / "system.yaml"
    path.write_text(
        "robots:\n- model: fr3\n  driver: franka\n  mode: torque\n  simulator: {watchdog_cycles: 7}\n"
        "  franka: {ip: 127.0.0.3, realtime: ignore, speed_fraction: 0.1}\nrun: {rt_priority: 10}\n"
    )
    config = FrankaConfig.from_args(["--config", str(path)])
    assert (config.robot_ip, config.robot, config.mode.value, config.watchdog_cycles) == (
        "127.0.0.3",
        "fr3",
        "torque",
        7,
    )
    assert (config.realtime, config.speed_fraction, config.rt_priority) == ("ignore", 0.1, 11)
    config = FrankaConfig.from_args(["--config", str(path), "--robot-ip", "127.0.0.4", "--speed-fraction", "0.5"])
    assert (config.robot_ip, config.speed_fraction) == ("127.0.0.4", 0.5)


def test_recover_without_a_driver_says_so():
    started = time.monotonic()
    out = esb("robot", "recover", "--robot", "fr3", "--connect", "tcp/127.0.0.1:1")
    assert out.returncode == 2 and out.stderr.startswith("esb: error: no FR3 driver is alive"), out.stderr
    assert time.monotonic() - started < 20, "waited for the request's timeout instead of the driver's token"


def test_the_fr3_arm_has_the_data_sheet_s_limits_inside_the_urdf_s():
    arm = load_arm("fr3")
    assert arm.joint_names == fr3.JOINT_NAMES and arm.ee_frame == "link8" and arm.robot_key == "fr3"
    np.testing.assert_array_equal(arm.lower, fr3.POSITION_LOWER)
    np.testing.assert_array_equal(arm.velocity_limits, fr3.VELOCITY_LIMITS)
    np.testing.assert_array_equal(arm.torque_limits, fr3.TORQUE_LIMITS)
    assert arm.within_limits(fr3.DEFAULT_Q0)
    np.testing.assert_array_equal(arm.armature, fr3.ARMATURE)


def test_franka_sim_s_model_has_the_controller_s_armature():
    from esb_franka import sim_server  # imports only mujoco, as in franka-sim's environment

    assert sim_server.ARMATURE == fr3.ARMATURE
    assert fr3.model_path() == sim_server.DEFAULT_URDF


def test_the_speed_envelope_closes_at_each_end_of_a_range():
    low, high = fr3.velocity_envelope(fr3.DEFAULT_Q0)
    assert (low < 0).all() and (high > 0).all() and (high <= fr3.VELOCITY_LIMITS).all()
    low, high = fr3.velocity_envelope(fr3.POSITION_UPPER)
    assert (high == 0).all() and (low < 0).all()
    low, high = fr3.velocity_envelope(fr3.POSITION_LOWER)
    assert (low == 0).all() and (high > 0).all()
