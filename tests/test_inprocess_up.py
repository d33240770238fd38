"""`esb up --in-process`'s start-up checks: what it cannot run is a one-line error, and nothing is written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from e2e_system import in_process_env


def _up(*args: str) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "esb_supervisor", "up", "--in-process", "--scenario", "paper_short", *args]
    return subprocess.run(command, capture_output=True, text=True, env=in_process_env(), timeout=300)


@pytest.mark.parametrize(
    ("flags", "said"),
    [
        (("--secure", "--no-log"), "--secure and --foxglove need `esb up`'s processes"),
        (("--foxglove", "--no-log"), "--secure and --foxglove need `esb up`'s processes"),
    ],
)
def test_what_needs_processes_is_refused_in_one_line(flags, said):
    result = _up(*flags)
    assert result.returncode == 2 and said in result.stderr, result.stderr
    assert result.stderr.count("\n") == 1, result.stderr


def test_an_existing_log_is_refused_and_left_as_it_was(tmp_path):
    log = tmp_path / "run.mcap"
    log.write_bytes(b"an earlier run")
    result = _up("--until", "0.1", "--log", str(log))
    assert result.returncode == 2 and "already exists; choose another --log file" in result.stderr, result.stderr
    assert log.read_bytes() == b"an earlier run"


def test_a_short_run_records_every_cycle_and_says_how_fast(tmp_path):
    log = tmp_path / "run.mcap"
    result = _up("--until", "0.3", "--no-camera", "--log", str(log))
    assert result.returncode == 0, result.stderr
    assert "reached t=0.300 s (until 0.3 s)" in result.stdout and "x real time (100 cycles)" in result.stdout
    info = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "log", "info", str(log)], capture_output=True, text=True
    )
    assert info.returncode == 0, info.stderr
    assert "lost states (seq gaps) 0" in info.stdout and "101/101 states answered" in info.stdout, info.stdout


def test_a_task_the_controller_rejects_stops_the_start_and_leaves_no_log(tmp_path):
    paper = (Path(__file__).parents[1] / "common" / "esb_robots" / "scenarios" / "paper_short.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(paper.replace("frame: ee, target: [0.3, 0.2, 0.8]", "frame: nosuch, target: [0.3, 0.2, 0.8]"))
    log = tmp_path / "run.mcap"
    command = [sys.executable, "-m", "esb_supervisor", "up", "--in-process", "--scenario", str(bad)]
    result = subprocess.run(
        [*command, "--until", "0.1", "--no-camera", "--log", str(log)],
        capture_output=True,
        text=True,
        env=in_process_env(),
        timeout=300,
    )
    assert result.returncode == 2, result.stderr
    assert "the controller rejected task 'p1' of bad.yaml: task 'p1': unknown frame 'nosuch'" in result.stderr
    assert not log.exists()
