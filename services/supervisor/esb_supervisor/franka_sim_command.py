"""Where franka-sim is and how `esb franka-sim` starts it: franka-sim's own interpreter (its virtual environment,
made by scripts/setup-franka-sim.sh, or `--python PATH`) running services/franka/esb_franka/sim_server.py (a
script of franka-sim's environment, not imported here), on a loopback address."""

from __future__ import annotations

import ipaddress
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]  # the checkout
SERVER = ROOT / "services" / "franka" / "esb_franka" / "sim_server.py"
DEFAULT_PYTHON = ROOT / ".venv-franka-sim" / "bin" / "python"
SETUP_HINT = "bash scripts/setup-franka-sim.sh"


class FrankaSimError(ValueError):
    """franka-sim cannot be started as asked; the message says why and what to do."""


def is_loopback(host: str) -> bool:
    """True for an address of 127.0.0.0/8 or ::1; False for a name or another address."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def python(configured: str | None = None) -> Path:
    """franka-sim's interpreter: `configured` (--python), else the checkout's .venv-franka-sim."""
    path = Path(configured) if configured else DEFAULT_PYTHON
    if not path.exists():
        where = f"--python {configured}" if configured else str(path)
        raise FrankaSimError(f"franka-sim is not installed ({where} does not exist): run {SETUP_HINT}")
    return path


def command(
    host: str = "127.0.0.1",
    enforce_motion_limits: bool = False,
    enforce_comm: bool = False,
    interpreter: str | None = None,
) -> list[str]:
    """The command line that serves franka-sim's FR3 on `host`, a loopback address (any of 127.0.0.0/8)."""
    if not is_loopback(host):
        raise FrankaSimError(
            f"--host {host}: franka-sim serves on a loopback address only (127.0.0.1 .. 127.255.255.254)"
        )
    return [
        str(python(interpreter)),
        str(SERVER),
        "--host",
        host,
        *(["--enforce-motion-limits"] if enforce_motion_limits else []),
        *(["--enforce-comm-constraints"] if enforce_comm else []),
    ]
