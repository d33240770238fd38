"""bench/faults.py --short as a test, alone on the machine: no other system of a test module may be up meanwhile
(next to test_e2e_faults.py's real-time systems, kept up until their module's end, its camera process starved
and lost its liveliness token: CI 2026-12-22)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from e2e_system import REPO

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_the_short_fault_bench_meets_its_targets(tmp_path):
    """bench/faults.py --short (about a minute): malformed payloads and queries, forged commands and invalid
    requests against `esb up` in lockstep and real time; a crash like issue 21's misses malformed.crashes."""
    out = tmp_path / "faults.json"
    bench = [sys.executable, str(REPO / "bench" / "faults.py"), "--short", "--out", str(out)]
    env = dict(os.environ, MUJOCO_GL="egl")
    env.pop("ESB_CONFIG", None)  # the bench gives each system it starts a file (and a router) of its own
    proc = subprocess.run(bench, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert out.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads(out.read_text())
    assert "error" not in result, (result["error"], result.get("console_tail"))
    missed = {path: t for path, t in result["targets"].items() if not t["met"]}
    assert not missed, (missed, result.get("malformed", {}).get("crashed"))
    assert proc.returncode == 0, proc.stdout[-3000:]
