"""Which arm a recording ran: the recorder writes ESB_MODEL (default: the iiwa 7) into its run metadata and
`esb log info` shows it, as text and JSON; a log from before there were other arms shows it unknown / null.
Logs are scripted (tests/scripted_log.py); test_log_recorder checks a real recording."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from scripted_log import Cycle, write_log

from esb_recorder.recorder import RecorderConfig, model_from_env
from esb_robots.catalog import DEFAULT_MODEL, MODEL_ENV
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


def test_the_recorder_takes_the_model_from_the_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(MODEL_ENV, raising=False)
    assert model_from_env() == DEFAULT_MODEL == RecorderConfig(tmp_path / "a.mcap").model
    monkeypatch.setenv(MODEL_ENV, "")  # set but empty, as compose leaves an unset variable: the default
    assert model_from_env() == DEFAULT_MODEL
    monkeypatch.setenv(MODEL_ENV, "/arms/my_arm.urdf")  # a user's description: recorded as given
    assert RecorderConfig(tmp_path / "b.mcap").model == "/arms/my_arm.urdf"
