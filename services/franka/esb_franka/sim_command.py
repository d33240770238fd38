"""Where franka-sim is and how `esb franka-sim` starts it: franka-sim's own interpreter (its virtual environment,
made by scripts/setup-franka-sim.sh) running esb_franka/sim_server.py, on a loopback address."""

from __future__ import annotations

import os
from pathlib import Path

from esb_franka.fci import is_loopback

PYTHON_ENV = "ESB_FRANKA_SIM_PYTHON"  # franka-sim's interpreter, where it is not the checkout's .venv-franka-sim
SERVER = Path(__file__).with_name("sim_server.py")
DEFAULT_VENV = Path(__file__).resolve().parents[3] / ".venv-franka-sim"
SETUP_HINT = "bash scripts/setup-franka-sim.sh"


class FrankaSimError(ValueError):
    """franka-sim cannot be started as asked; the message says why and what to do."""


def python() -> Path:
    """franka-sim's interpreter: $ESB_FRANKA_SIM_PYTHON, else the checkout's .venv-franka-sim."""
    configured = os.environ.get(PYTHON_ENV)
    path = Path(configured) if configured else DEFAULT_VENV / "bin" / "python"
    if not path.exists():
        where = f"{PYTHON_ENV}={configured}" if configured else str(path)
        raise FrankaSimError(f"franka-sim is not installed ({where} does not exist): run {SETUP_HINT}")
    return path


def command(host: str = "127.0.0.1", enforce_motion_limits: bool = False, enforce_comm: bool = False) -> list[str]:
    """The command line that serves franka-sim's FR3 on `host`, a loopback address (any of 127.0.0.0/8)."""
    if not is_loopback(host):
        raise FrankaSimError(
            f"--host {host}: franka-sim serves on a loopback address only (127.0.0.1 .. 127.255.255.254)"
        )
    return [
        str(python()),
        str(SERVER),
        "--host",
        host,
        *(["--enforce-motion-limits"] if enforce_motion_limits else []),
        *(["--enforce-comm-constraints"] if enforce_comm else []),
    ]
