"""`esb config show --json` fed to `esb up -f`: the resolved default system plays the default scenario."""

from __future__ import annotations

import subprocess
import sys

import pytest
from e2e_system import free_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_the_shown_default_runs_under_esb_up(tmp_path):
    shown = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "config", "show", "--json"], capture_output=True, text=True
    )
    assert shown.returncode == 0, shown.stderr
    system = tmp_path / "system.json"
    system.write_text(shown.stdout)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    up = [sys.executable, "-m", "esb_supervisor", "up", "-f", str(system), "--lockstep", "--no-camera"]
    result = subprocess.run(
        [*up, "--until", "3", "--no-log", "--on-failure", "stop", "--connect", endpoint],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    out = result.stdout
    assert "esb up: added 4 task(s): p1, p2, z3, v; fixed at controller start-up: joint_limits" in out  # paper.yaml
    assert "[controller] esb_controller: robot iiwa, model iiwa7 (7 joints), solver osqp, kappa 10000" in out
    assert "esb up: reached t=" in out
