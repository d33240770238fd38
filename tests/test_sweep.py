"""`esb sweep`: every combination of the --set values runs in-process, a log each, and one summary of them all;
a --set that cannot run is a one-line error before anything runs (no folder, no log)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from e2e_system import in_process_env

from esb_inprocess.sweep_grid import GridError, grid, parse_setting
from esb_robots import scenario


def _sweep(*args: str) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "esb_supervisor", "sweep", *args]
    return subprocess.run(command, capture_output=True, text=True, env=in_process_env(), timeout=900)


@pytest.mark.parametrize(
    ("option", "said"),
    [
        ("kapa=1e2", "unknown name 'kapa'; known: kappa"),
        ("kappa=1e2,x", "'x' is not a number"),
        ("kappa=-1", "must be a finite number > 0"),
        ("kappa", "expected NAME=V1,V2,..."),
        ("p9.gain=2", "has no task 'p9'; its tasks: p1, p2, z3, v"),
        ("p1.colour=2", "task 'p1' has no number 'colour'; its numbers: gain, k"),
        ("mode=position", "mode 'position' is not one of velocity, torque"),
        ("model=panda", "is written for the iiwa7"),
    ],
)
def test_a_bad_set_is_a_one_line_error_before_anything_runs(tmp_path, option, said):
    out = tmp_path / "sweep"
    result = _sweep("paper_short", "--set", option, "-o", str(out))
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("esb: error: "), result.stderr
    assert said in result.stderr, result.stderr
    assert not out.exists()


def test_the_grid_is_every_combination_with_each_value_where_it_belongs():
    sc = scenario.load("paper_short")
    runs = grid(
        [parse_setting("kappa=1e2,1e4", sc), parse_setting("p1.gain=1,2", sc), parse_setting("mode=torque", sc)]
    )
    assert [r.label for r in runs] == [
        "kappa=100, p1.gain=1, mode=torque",
        "kappa=100, p1.gain=2, mode=torque",
        "kappa=10000, p1.gain=1, mode=torque",
        "kappa=10000, p1.gain=2, mode=torque",
    ]
    assert runs[3].controller_flags == ("--kappa", "10000.0")
    assert runs[3].up_flags == ("--mode", "torque") and runs[3].tasks == {"p1": {"gain": 2.0}}
    with pytest.raises(GridError, match="kappa is given twice"):
        grid([parse_setting("kappa=1", sc), parse_setting("kappa=2", sc)])


@pytest.mark.slow
def test_a_sweep_of_kappa_writes_a_log_per_run_and_a_summary_of_them(tmp_path):
    out = tmp_path / "sweep"
    result = _sweep(
        "paper_short", "--set", "kappa=1e2,1e4", "--jobs", "2", "-o", str(out), "--until", "4", "--no-camera"
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert sorted(p.name for p in out.glob("*.mcap")) == ["run-01.mcap", "run-02.mcap"]
    summary = json.loads((out / "summary.json").read_text())
    runs = summary["runs"]
    assert [r["values"] for r in runs] == [{"kappa": 100.0}, {"kappa": 10000.0}]
    for r in runs:
        assert r["ok"] and r["qp_failures"] == 0 and r["holds"] == 0, r
        assert r["sim_s"] >= 4.0 and r["min_safety_h"] > 0
        assert [s["stack"] for s in r["segments"]] == ["empty", "p1 < v"]
    # kappa weighs p1 over v in p1 < v: the runs differ from the first stack change on
    assert runs[0]["segments"][1]["top_h_end"] != runs[1]["segments"][1]["top_h_end"]
    text = (out / "summary.md").read_text()
    assert "| run-01 | kappa=100 | yes |" in text and "| run-02 | kappa=10000 | yes |" in text
    assert (out / "h.png").stat().st_size > 10_000
    assert "2 of 2 run(s) ok" in result.stdout
