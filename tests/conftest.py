"""Shared test helpers. Docker tests are skipped, with a message, where no Docker engine answers."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

# MuJoCo fixes its GL backend at first import: headless EGL on Mesa for every test, whatever imports it first.
os.environ.setdefault("MUJOCO_GL", "egl")


def _docker_engine_answers() -> bool:
    if not shutil.which("docker"):
        return False
    try:
        return subprocess.run(["docker", "info"], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def pytest_collection_modifyitems(config, items):
    docker_items = [item for item in items if "docker" in item.keywords]
    if docker_items and not _docker_engine_answers():
        skip = pytest.mark.skip(reason="no Docker engine answers (`docker info` failed): docker tests skipped")
        for item in docker_items:
            item.add_marker(skip)
