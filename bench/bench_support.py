"""What the bench scripts share: a free loopback port for their own router, and the results file."""

from __future__ import annotations

import json
import os
import socket
import tempfile
from pathlib import Path


def service_env(endpoint: str, **extra: str) -> dict[str, str]:
    """The environment of services started by hand on `endpoint`: ESB_CONFIG names a system file whose
    network.router it is."""
    path = Path(tempfile.mkdtemp(prefix="esb-bench-")) / "system.json"
    path.write_text(json.dumps({"network": {"router": endpoint}}))
    return dict(os.environ, ESB_CONFIG=str(path), **extra)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_results(path: Path, result: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
