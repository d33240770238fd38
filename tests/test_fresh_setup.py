"""The README's set-up on fresh Debian 12 and 13 machines, as a normal user with sudo, in clean containers.

Each container is a debootstrap minbase of the suite plus sudo (docker/build-fresh-debian.sh): its own Python
(3.11 on Debian 12, 3.13 on Debian 13), none of this machine's. The checkout goes in as files; the user runs the
README's commands in login shells: `bash scripts/setup.sh`, then `esb --help`, a short lockstep run and a fast
selection of the tests with the README's test command. The machine's pip settings (its config file, the
certificate they name, the PIP_* variables) are passed in, as a user's machine has its own.
"""

from __future__ import annotations

import configparser
import os
import shutil
import subprocess
import tarfile
import uuid
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from docker_support import run

pytestmark = [pytest.mark.docker, pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
FAST_TESTS = "tests/test_core_qp.py tests/test_core_stack.py tests/test_sim_render.py tests/test_vision_detector.py"
PIP_CACHE = Path("/var/tmp/esb-fresh-pip-cache")  # downloads only: kept between runs, shared by the suites
HOST_CERT = "/etc/esb-host-pip/cert.pem"


def _fresh_image(suite: str) -> str:
    if os.geteuid() != 0 or not shutil.which("debootstrap"):
        pytest.skip(
            f"building a fresh {suite} root file system needs root and debootstrap (apt-get install debootstrap)"
        )
    return run(["bash", str(ROOT / "docker" / "build-fresh-debian.sh"), suite], timeout=1800).strip()


def _source_tar(into: Path) -> Path:
    """The checkout's files as git sees them (tracked and new, not ignored): no venv, no caches, no logs."""
    names = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.split(b"\0")
    tar = into / "esb-stack.tar"
    with tarfile.open(tar, "w") as out:
        for name in filter(None, names):
            path = ROOT / name.decode()
            if path.exists():
                out.add(path, arcname=name.decode(), recursive=False)
    return tar


def _pip_settings() -> tuple[list[str], list[str]]:
    """docker run arguments (mounts, environment) that give the container this machine's pip settings."""
    mounts: list[str] = []
    env: list[str] = []
    cert = os.environ.get("PIP_CERT")
    if Path("/etc/pip.conf").is_file():
        mounts += ["-v", "/etc/pip.conf:/etc/pip.conf:ro"]
        conf = configparser.ConfigParser()
        conf.read("/etc/pip.conf")
        cert = cert or conf.get("global", "cert", fallback=None)
    if cert and Path(cert).is_file():
        # At a path of its own: the container's own bundle stays its own (apt and ca-certificates manage it).
        mounts += ["-v", f"{cert}:{HOST_CERT}:ro"]
        env += ["-e", f"PIP_CERT={HOST_CERT}"]
    for name, value in os.environ.items():
        if not name.startswith("PIP_") or name == "PIP_CERT":
            continue
        if name == "PIP_FIND_LINKS" and not Path(value).is_dir():
            continue  # a local folder this machine names but does not have
        if name == "PIP_FIND_LINKS":
            mounts += ["-v", f"{value}:{value}:ro"]
        env += ["-e", f"{name}={value}"]
    return mounts, env


def _as_user(container: str, script: str, timeout: float) -> str:
    """`script` in a new login shell of the container's normal user (its ~/.profile read, as after a log-in)."""
    return run(["docker", "exec", "-u", "esb", "-w", "/home/esb", container, "bash", "-lc", script], timeout=timeout)


SUITES = {"bookworm": "3.11", "trixie": "3.13"}  # Debian 12 and 13, and the Python each ships


@pytest.fixture(scope="module")
def set_ups(tmp_path_factory) -> dict[str, BaseException | None]:
    """The README's set-up in each suite's container, both at once (most of each is waiting on downloads and
    installs): None where every step passed, else what failed."""
    images = {suite: _fresh_image(suite) for suite in SUITES}  # skips where none can be built
    tar = _source_tar(tmp_path_factory.mktemp("fresh"))
    PIP_CACHE.mkdir(parents=True, exist_ok=True)
    os.chown(PIP_CACHE, 1000, 1000)
    with ThreadPoolExecutor(max_workers=len(SUITES)) as pool:
        futures = {s: pool.submit(_set_up, images[s], tar, s, python) for s, python in SUITES.items()}
    return {suite: future.exception() for suite, future in futures.items()}


@pytest.mark.parametrize("suite", SUITES)
def test_readme_setup_on_a_fresh_debian(set_ups: dict[str, BaseException | None], suite: str) -> None:
    if (failure := set_ups[suite]) is not None:
        raise failure


def _set_up(image: str, tar: Path, suite: str, python: str) -> None:
    """In a new container of `image`, as its user: the README's set-up, twice, then `esb` and the fast tests."""
    mounts, env = _pip_settings()
    name = f"esb-fresh-{suite}-{uuid.uuid4().hex[:8]}"
    cache = ["-v", f"{PIP_CACHE}:/home/esb/.cache/pip"]
    run(["docker", "run", "-d", "--rm", "--name", name, *mounts, *env, *cache, image, "sleep", "infinity"])
    try:
        run(["docker", "cp", str(tar), f"{name}:/tmp/esb-stack.tar"])
        assert _as_user(name, "command -v python3 || echo none", 60).strip() == "none", (
            "a fresh minbase has no Python: the set-up must install it"
        )
        _as_user(name, "mkdir esb-stack && tar -xf /tmp/esb-stack.tar -C esb-stack", 120)

        first = _as_user(name, "cd esb-stack && bash scripts/setup.sh", 1500)
        assert "installing Debian packages" in first and "creating the virtual environment" in first, first
        assert f"Python {python}" in first, first
        again = _as_user(name, "cd esb-stack && bash scripts/setup.sh", 300)
        assert "installing" not in again and "creating" not in again and "linked" not in again, (
            f"a second set-up changed something:\n{again}"
        )

        # A new login shell: ~/.local/bin is on PATH now that it exists (Debian's ~/.profile), nothing activated.
        assert _as_user(name, "command -v esb", 60).strip() == "/home/esb/.local/bin/esb"
        assert "usage" in _as_user(name, "esb --help", 120).lower()
        _as_user(name, "cd esb-stack && esb up --lockstep --no-camera --until 3 --no-log", 600)
        tests = _as_user(name, f"cd esb-stack && bash scripts/test.sh -p no:cacheprovider {FAST_TESTS}", 900)
        assert " passed" in tests, tests  # and run() checked the script's exit status
        venv_python = _as_user(name, "esb-stack/.venv/bin/python -c 'import sys; print(sys.base_prefix)'", 60)
        assert venv_python.strip() == "/usr", f"the venv must be made from the container's own Python: {venv_python}"
    finally:
        subprocess.run(["docker", "rm", "-f", name], capture_output=True)
