"""Logs written before the narrow contract (every JointState with its hold_reason, lockstep, camera_frame, mode and
wrong_mode_commands; no robot/status) stay readable by every `esb log` command, and tell the same holds as a log of
today's contract of the same run. Both logs are scripted (tests/scripted_log.py: the earlier one under its own
schema, as its recorder stored it)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from scripted_log import HOLD_REASON, Cycle, write_log

from esb_robots import iiwa7
from esb_supervisor.cli import main

CONTRACTS = ("earlier", "narrow")


def _cycles() -> list[Cycle]:
    """2 s of the empty stack then p1, with a hold of 0.3 s from t = 0.9 s (the command a u per joint)."""
    out = []
    for k in range(1, 668):
        t = k * 0.003
        stack = "empty" if t < 0.5 else "p1"
        out.append(Cycle(t, stack, [0.01] * 7, task_h={"p1": 0.1}, holding=0.9 <= t < 1.2))
    return out


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("contracts")
    names = list(iiwa7.JOINT_NAMES)
    out = {}
    for contract in CONTRACTS:
        out[contract] = tmp / f"{contract}.mcap"
        write_log(out[contract], _cycles(), model="iiwa7", joints=names, contract=contract)
    return out


def _esb(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    code = main(list(args))
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_the_earlier_log_has_the_earlier_schema(logs: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    first = json.loads(_esb(capsys, "log", "cat", str(logs["earlier"]), "--topic", "joint_state", "--limit", "1"))
    text = json.dumps(first)
    assert '"lockstep": true' in text and '"mode": "velocity"' in text  # the test's premise: the earlier schema
    command = _esb(capsys, "log", "cat", str(logs["earlier"]), "--topic", "joint_command", "--limit", "1")
    assert '"mode": "velocity"' in command and '"velocity": [0.01' in command  # a repeated u, not the oneof
    for contract, robot_status in (("earlier", False), ("narrow", True)):
        info = json.loads(_esb(capsys, "log", "info", str(logs[contract]), "--json"))
        assert ("esb/iiwa/robot/status" in info["topics"]) is robot_status
        assert info["mode"] == "velocity"


@pytest.mark.parametrize("contract", CONTRACTS)
def test_info_tells_the_hold_and_its_reason(
    logs: dict[str, Path], contract: str, capsys: pytest.CaptureFixture[str]
) -> None:
    info = json.loads(_esb(capsys, "log", "info", str(logs[contract]), "--json"))
    holds = info["cycles"]["holds"]
    assert len(holds) == 1 and holds[0]["reason"] == HOLD_REASON and holds[0]["t"] == pytest.approx(0.9, abs=0.01)
    assert HOLD_REASON in _esb(capsys, "log", "info", str(logs[contract]))
    assert [e["kind"] for e in info["timeline"]["events"]] == ["stack"]  # the kind's word, either schema
    commands = [(s["commands"], s["command_max_abs"]) for s in info["segments"]]
    assert commands[-1][0] > 400 and commands[-1][1] == pytest.approx([0.01] * 7)  # u, read from either schema


@pytest.mark.parametrize("contract", CONTRACTS)
def test_every_log_command_reads_it(
    logs: dict[str, Path], contract: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = str(logs[contract])
    assert _esb(capsys, "log", "plot", log, "-o", str(tmp_path / "plots")).strip()
    other = str(logs["narrow" if contract == "earlier" else "earlier"])
    assert _esb(capsys, "log", "compare", log, other, "-o", str(tmp_path / "compare")).strip()
    _esb(capsys, "log", "export", log, "--csv", str(tmp_path / "csv"))
    assert (tmp_path / "csv").is_dir() and any((tmp_path / "csv").iterdir())
    assert len(_esb(capsys, "log", "cat", log, "--limit", "20").splitlines()) == 20
    _esb(capsys, "log", "recover", log, "-o", str(tmp_path / "recovered.mcap"))
    _esb(capsys, "log", "snapshot", log, "--at", "1.0", "-o", str(tmp_path / "at1.png"), "--size", "160x120")
    assert (tmp_path / "at1.png").stat().st_size > 0
