"""Which arm a recording ran: the recorder writes its robot's model (the system file's; default: the iiwa 7)
into its run metadata and `esb log info` shows it, as text and JSON; a log from before there were other arms
shows it unknown / null.
Logs are scripted (tests/scripted_log.py); test_log_recorder checks a real recording."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from scripted_log import Cycle, write_log

from esb_recorder.cli import add_arguments, recorder_config
from esb_robots.catalog import DEFAULT_MODEL
from esb_supervisor.cli import main


def info(capsys: pytest.CaptureFixture[str], path: Path, *extra: str) -> str:
    assert main(["log", "info", str(path), *extra]) == 0
    return capsys.readouterr().out


def scripted(path: Path, model: str | None) -> Path:
    write_log(path, [Cycle(k * 0.003, "p1", [0.0] * 6) for k in range(20)], robot="ur5", model=model)
    return path


def test_the_model_is_shown_as_text_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = scripted(tmp_path / "ur5.mcap", "ur5")
    assert info(capsys, path).splitlines()[1] == "model: ur5"
    assert json.loads(info(capsys, path, "--json"))["model"] == "ur5"


def test_an_older_log_without_a_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = scripted(tmp_path / "old.mcap", None)
    assert info(capsys, path).splitlines()[1] == "model: unknown (not recorded)"
    assert json.loads(info(capsys, path, "--json"))["model"] is None


def test_the_recorder_takes_the_model_from_the_system_file(tmp_path: Path) -> None:
    def model(*argv: str) -> str:
        import argparse

        parser = argparse.ArgumentParser()
        add_arguments(parser)
        return recorder_config(parser.parse_args(["--dir", str(tmp_path), *argv])).model

    assert model() == DEFAULT_MODEL
    system = tmp_path / "system.yaml"
    system.write_text("robots:\n  - {model: /arms/my_arm.urdf, ee_frame: tool0, scenario: x.yaml}\n")
    assert model("--config", str(system)) == "/arms/my_arm.urdf"  # a user's description: recorded as given
