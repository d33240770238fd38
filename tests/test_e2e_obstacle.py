"""The obstacle scenarios end to end, in process (`esb up --in-process --no-camera`, the simulator's MuJoCo arm and
the controller's cycle, recorded): on each shipped arm `obstacle` (its variant, resolved for the arm) reaches its
top task going over the box and `obstacle_moving` holds while the sphere passes, with every distance task's
`min_distance` (`esb log info --json`, per segment) at least d_min - 1 mm over the whole run.

The ten runs are independent, deterministic (lockstep in one process) and take about half a minute each: they
run two at a time, one per core, before the first test (CI's time)."""

from __future__ import annotations

import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from e2e_system import in_process_env

from esb_robots.catalog import SHIPPED

D_MIN = 0.03  # [m], the scenarios' boxes and spheres
REACHED = 0.01  # [m] the hand within this of the target: h = -k/2 e^2 with k = 20 above -10 REACHED^2


SCENARIOS = ("obstacle", "obstacle_moving")


def run(tmp_path: Path, model: str, scenario: str) -> dict:
    log = tmp_path / f"{scenario}_{model}.mcap"
    up = [sys.executable, "-m", "esb_supervisor", "up", "--in-process", "--no-camera", "--model", model,
          "--scenario", scenario, "--log", str(log)]  # fmt: skip
    result = subprocess.run(up, capture_output=True, text=True, env=in_process_env(), timeout=600)
    assert result.returncode == 0, result.stderr
    info = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "log", "info", "--json", str(log)], capture_output=True, text=True
    )
    assert info.returncode == 0, info.stderr
    return json.loads(info.stdout)


@pytest.fixture(scope="module")
def infos(tmp_path_factory) -> dict:
    """`esb log info --json` of each (model, scenario) run, or the AssertionError its run or info ended in."""
    tmp = tmp_path_factory.mktemp("obstacle")
    runs = [(model, scenario) for model in SHIPPED for scenario in SCENARIOS]
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {key: pool.submit(run, tmp, *key) for key in runs}
    out = {}
    for key, future in futures.items():
        try:
            out[key] = future.result()
        except AssertionError as exc:
            out[key] = exc
    return out


def info_of(infos: dict, model: str, scenario: str) -> dict:
    info = infos[(model, scenario)]
    if isinstance(info, AssertionError):
        raise info
    return info


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize("model", list(SHIPPED))
def test_obstacle_reaches_its_target_over_the_box_keeping_d_min(infos, model):
    info = info_of(infos, model, "obstacle")
    assert info["model"] == model or model in str(info.get("model"))
    segments = info["segments"]
    least = min(s["min_distance"]["box"] for s in segments)
    assert least >= D_MIN - 1e-3, segments
    last = segments[-1]
    assert last["top_task"] == "p" and last["h_end"]["p"] > -10 * REACHED**2, last


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize("model", list(SHIPPED))
def test_obstacle_moving_keeps_d_min_while_the_sphere_passes(infos, model):
    segments = info_of(infos, model, "obstacle_moving")["segments"]
    assert min(s["min_distance"]["ball"] for s in segments) >= D_MIN - 1e-3, segments
    assert segments[-1]["top_task"] == "hold"
