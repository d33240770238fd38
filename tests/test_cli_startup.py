"""`esb` starts light: building its parser (every command does, `esb --help` included) loads none of the heavy
libraries a command may need later (the controller with OSQP and scipy, MuJoCo, OpenCV, matplotlib): each is
imported by the command that uses it. Before, `esb --help` loaded the controller through esb_core.task_specs
and the reproduce and stack-analysis commands, about a second of CPU for every command."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("esb_core.controller", "scipy.optimize", "osqp", "mujoco", "cv2", "matplotlib")


def test_building_the_esb_parser_loads_no_heavy_library():
    code = (
        "import json, sys\n"
        "from esb_supervisor import cli\n"
        "cli.build_parser()\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
