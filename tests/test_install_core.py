"""The core installs alone: `pip install esb-stack` with no extras gives esb_core (and esb_robots' pinocchio side)
with numpy, scipy, osqp, daqp and pinocchio only; the extras (sim, vision, system, all) bring the rest
(docs/install.md). Also: docker/requirements.py lists what the image needs, and `esb` without the extras says
what to install in one line."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HINT = 'pip install "esb-stack[all]"'

# The import names the extras bring (sim: mujoco, example-robot-data, opencv; vision: opencv, pupil-apriltags;
# system: zenoh, protobuf, mcap, foxglove, matplotlib, pydantic, zstandard): none may load with the core.
EXTRAS_MODULES = [
    "mujoco",
    "example_robot_data",
    "cv2",
    "pupil_apriltags",
    "zenoh",
    "google.protobuf",
    "mcap",
    "mcap_protobuf",
    "foxglove",
    "foxglove_schemas_protobuf",
    "matplotlib",
    "pydantic",
    "zstandard",
]
EXTRAS_DISTRIBUTIONS = ["mujoco", "example-robot-data", "opencv-python-headless", "eclipse-zenoh", "matplotlib"]

# Imports every module of esb_core and esb_robots but the two that build MuJoCo scenes (esb_robots.mujoco_scene and
# esb_robots.obstacle_geoms: the simulator's and the log renderer's, they need [sim]) and prints which of
# EXTRAS_MODULES are loaded afterwards.
IMPORT_THE_CORE = """
import importlib, json, pkgutil, sys
import esb_core, esb_robots
for package in (esb_core, esb_robots):
    for module in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
        if module.name not in ("esb_robots.mujoco_scene", "esb_robots.obstacle_geoms"):
            importlib.import_module(module.name)
print(json.dumps(sorted(m for m in sys.argv[1:] if m in sys.modules)))
"""

# One ESB step on the shipped iiwa 7 (its MJCF comes with the wheel) for the stack "p1 < z3", then a second
# after a 5 ms Euler step of u: the stability task p1 (h = -|e|^2) grows under u.
ONE_ESB_STEP = """
import json
import numpy as np
from esb_core.controller import ControllerConfig, EsbController
from esb_core.models import PinocchioModel
from esb_core.tasks import task_from_spec
from esb_robots import iiwa7
from esb_robots.catalog import load_arm
from esb_robots.pinocchio_arm import arm_model

model = PinocchioModel(arm_model(load_arm("iiwa7")))
specs = [
    {"name": "p1", "type": "position", "frame": "ee", "target": [0.3, 0.2, 0.8], "k": 1.0},
    {"name": "z3", "type": "coordinate", "frame": "link3", "axis": "z", "target": 0.45, "k": 100},
    {"name": "limits", "type": "joint_limits", "lower_deg": [-165, -115] * 3 + [-165],
     "upper_deg": [165, 115] * 3 + [165], "k": 4},
]
controller = EsbController(model, [task_from_spec(s) for s in specs], ControllerConfig(transition_time=0.0))
controller.set_stack("p1 < z3", 0.0)
first = controller.step(iiwa7.DEFAULT_Q0, 0.0)
second = controller.step(iiwa7.DEFAULT_Q0 + 0.005 * first.u, 0.005)
print(json.dumps({"ok": first.ok, "status": first.status, "u": first.u.tolist(), "h": [first.h("p1"), second.h("p1")]}))
"""


def _clean_env() -> dict[str, str]:
    """This environment without what would point a child Python at this checkout or at the test's venv."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}


def _run(argv: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(argv, cwd=cwd, env=_clean_env(), capture_output=True, text=True, timeout=timeout)


def test_the_core_loads_no_module_of_an_extra(tmp_path):
    result = _run([sys.executable, "-c", IMPORT_THE_CORE, *EXTRAS_MODULES], tmp_path)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == []


def test_docker_requirements_are_the_core_and_every_extra_once():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    optional = project["optional-dependencies"]
    expected = set(project["dependencies"]) | {
        r for extra in ("sim", "vision", "system", "video") for r in optional[extra] if not r.startswith("esb-stack")
    }
    result = _run([sys.executable, "docker/requirements.py", "pyproject.toml"], ROOT)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == len(set(lines)) and set(lines) == expected
    assert {"mujoco>=3.2", "pydantic>=2"} <= set(lines)  # what the core alone no longer brings
    assert lines[: len(project["dependencies"])] == project["dependencies"]


def test_docker_requirements_reject_an_unknown_extra_in_one_line():
    result = _run([sys.executable, "docker/requirements.py", "--extras", "simulator", "pyproject.toml"], ROOT)
    assert result.returncode == 2 and result.stdout == ""
    extras = ", ".join(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"])
    assert result.stderr.splitlines() == [f"requirements.py: pyproject.toml has no extra 'simulator'; it has: {extras}"]


def test_esb_without_zenoh_prints_the_install_hint():
    # zenoh made unimportable in this interpreter: `import zenoh` raises ModuleNotFoundError as when it is absent.
    code = "import sys; sys.modules['zenoh'] = None; from esb_supervisor.cli import main; sys.exit(main(['up']))"
    result = _run([sys.executable, "-c", code], ROOT)
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.splitlines() == [
        f"esb: the esb command needs esb-stack's extras (no module named 'zenoh'): {HINT}"
    ]


@pytest.mark.slow
def test_a_fresh_venv_with_no_extras_runs_an_esb_step(tmp_path):
    venv = tmp_path / "venv"
    try:
        _check_a_core_only_venv(venv, tmp_path)
    finally:
        shutil.rmtree(venv, ignore_errors=True)  # over 600 MB (pinocchio's libraries), kept by pytest otherwise


def _check_a_core_only_venv(venv: Path, tmp_path: Path) -> None:
    made = _run([sys.executable, "-m", "venv", str(venv)], tmp_path)
    assert made.returncode == 0, made.stderr
    python = str(venv / "bin" / "python")
    # A non-editable install from the checkout: pip builds the wheel (hatchling) and installs the core's deps.
    installed = _run([python, "-m", "pip", "install", "--quiet", str(ROOT)], tmp_path, timeout=900)
    assert installed.returncode == 0, installed.stderr[-3000:]

    absent = _run(
        [
            python,
            "-c",
            "import importlib.metadata as md, importlib.util as u, json, sys, esb_core\n"
            "mods = [m for m in ('mujoco', 'cv2', 'zenoh') if u.find_spec(m)]\n"
            "dists = []\n"
            "for d in sys.argv[1:]:\n"
            "    try: md.version(d); dists.append(d)\n"
            "    except md.PackageNotFoundError: pass\n"
            "print(json.dumps({'modules': mods, 'distributions': dists, 'esb_core': esb_core.__file__}))",
            *EXTRAS_DISTRIBUTIONS,
        ],
        tmp_path,
    )
    assert absent.returncode == 0, absent.stderr
    found = json.loads(absent.stdout)
    assert found["modules"] == [] and found["distributions"] == []
    assert Path(found["esb_core"]).is_relative_to(venv), "esb_core should come from the venv, not the checkout"

    loaded = _run([python, "-c", IMPORT_THE_CORE, *EXTRAS_MODULES], tmp_path)
    assert loaded.returncode == 0, loaded.stderr
    assert json.loads(loaded.stdout) == []

    stepped = _run([python, "-c", ONE_ESB_STEP], tmp_path)
    assert stepped.returncode == 0, stepped.stderr
    step = json.loads(stepped.stdout)
    assert step["ok"], step["status"]
    assert len(step["u"]) == 7 and max(abs(x) for x in step["u"]) > 1e-3
    assert step["h"][1] > step["h"][0]

    esb = _run([str(venv / "bin" / "esb"), "up"], tmp_path)
    assert esb.returncode == 2 and "Traceback" not in esb.stderr
    lines = esb.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("esb: the esb command needs esb-stack's extras (")
    assert lines[0].endswith(HINT)
