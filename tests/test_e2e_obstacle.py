"""The obstacle scenarios end to end, in process (`esb up --in-process --no-camera`, the simulator's MuJoCo arm and
the controller's cycle, recorded): on each shipped arm `obstacle` (its variant, resolved for the arm) reaches its
top task going over the box and `obstacle_moving` holds while the sphere passes, with every distance task's
`min_distance` (`esb log info --json`, per segment) at least d_min - 1 mm over the whole run."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from e2e_system import in_process_env

from esb_robots.catalog import SHIPPED

D_MIN = 0.03  # [m], the scenarios' boxes and spheres
REACHED = 0.01  # [m] the hand within this of the target: h = -k/2 e^2 with k = 20 above -10 REACHED^2


def run(tmp_path, model: str, scenario: str) -> dict:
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


@pytest.mark.slow
@pytest.mark.parametrize("model", list(SHIPPED))
def test_obstacle_reaches_its_target_over_the_box_keeping_d_min(tmp_path, model):
    info = run(tmp_path, model, "obstacle")
    assert info["model"] == model or model in str(info.get("model"))
    segments = info["segments"]
    least = min(s["min_distance"]["box"] for s in segments)
    assert least >= D_MIN - 1e-3, segments
    last = segments[-1]
    assert last["top_task"] == "p" and last["h_end"]["p"] > -10 * REACHED**2, last


@pytest.mark.slow
@pytest.mark.parametrize("model", list(SHIPPED))
def test_obstacle_moving_keeps_d_min_while_the_sphere_passes(tmp_path, model):
    segments = run(tmp_path, model, "obstacle_moving")["segments"]
    assert min(s["min_distance"]["ball"] for s in segments) >= D_MIN - 1e-3, segments
    assert segments[-1]["top_task"] == "hold"
