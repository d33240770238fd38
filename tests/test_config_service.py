"""How a service takes its section of the system file (esb_config.service): --config and --robot, the file's
values as its flags' defaults, and a bad value named by its flag, one line each, without a traceback."""

from __future__ import annotations

import json

import pytest

from esb_config.load import SystemFileError
from esb_config.service import settings_for
from esb_controller.config import ControllerServiceConfig
from esb_vision.config import VisionConfig


@pytest.fixture
def two_robots(tmp_path, monkeypatch):
    monkeypatch.delenv("ESB_CONFIG", raising=False)
    path = tmp_path / "system.json"
    robots = [
        {"name": "left", "controller": {"weights": {"kappa": 1000.0}, "solver": "daqp"}},
        {"name": "right", "model": "panda", "vision": {"tag_size": 0.2}},
    ]
    path.write_text(json.dumps({"robots": robots, "network": {"router": "tcp/10.0.0.1:7447"}}))
    return path


def test_each_robot_of_a_file_gets_its_own_section(two_robots):
    left = ControllerServiceConfig.from_args(["--config", str(two_robots), "--robot", "left"])
    assert (left.robot, left.solver, left.weights.kappa, left.arm.name) == ("left", "daqp", 1000.0, "iiwa7")
    assert left.session.connect == ["tcp/10.0.0.1:7447"]
    right = VisionConfig.from_args(["--config", str(two_robots), "--robot", "right"])
    assert (right.robot, right.tag_size) == ("right", 0.2)
    with pytest.raises(SystemFileError, match=r"robots: no robot 'middle' \(robots: left, right\)"):
        settings_for(["--config", str(two_robots), "--robot", "middle"])


def test_a_flag_overrides_the_file_and_esb_config_names_it(two_robots, monkeypatch):
    monkeypatch.setenv("ESB_CONFIG", str(two_robots))
    config = ControllerServiceConfig.from_args(["--robot", "left", "--kappa", "50", "--connect", "tcp/h:1"])
    assert config.weights.kappa == 50.0 and config.solver == "daqp" and config.session.connect == ["tcp/h:1"]


def test_without_a_file_the_default_system_and_standalone_defaults(monkeypatch):
    monkeypatch.delenv("ESB_CONFIG", raising=False)
    config = ControllerServiceConfig.from_args(["--robot", "r7"])
    assert config.robot == "r7" and config.weights.kappa == 1e4 and config.transition_time == 1.5
    assert config.safety_file is None and config.rt_priority == 0  # `esb up`'s settings only come with a file


def test_bad_flags_are_one_line_each_named_by_the_flag(capsys, monkeypatch):
    monkeypatch.delenv("ESB_CONFIG", raising=False)
    with pytest.raises(SystemExit):
        ControllerServiceConfig.from_args(["--kappa", "0.5", "--max-tasks", "0", "--controller", "esb"])
    err = capsys.readouterr().err
    assert "error: --kappa: must be > 1, got 0.5\n--max-tasks: must be >= 1, got 0" in err and "Traceback" not in err
