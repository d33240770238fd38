"""A task type of one's own, end to end, with nothing changed in the package.

PostureTask is defined here, in this test module. `esb up --lockstep --no-camera` runs router, simulator and
controller as separate processes with ESB_TASK_MODULES naming this module (its folder on PYTHONPATH): the
supervisor reads the type in the scenario file, the controller builds it, and `esb task add` adds a second
one while the system runs. The scenario's safety list also holds joint velocity limits, an input limit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from e2e_system import Capture, Process, free_port, service_env, task_h, wait_for

from esb_core.models.base import RobotModel
from esb_core.tasks import Task, TaskSpecError, TaskValue, param, scalar
from esb_runtime.msgs import esb_pb2 as pb

pytestmark = [pytest.mark.integration, pytest.mark.slow]


class PostureTask(Task, type_name="posture"):
    """h = -k/2 (q_j - q_d)^2: joint `joint` (0-based) at the target q_d [rad]; k > 0, gain the class-K gamma
    [1/s] (eq. 7: dh/dq u >= -gain h - delta, so |q_j - q_d| decays at the rate gain/2)."""

    joint: int = param(doc="the joint, 0-based", minimum=0)
    target: float = param(doc="q_d [rad]")
    k: float = param(default=1.0, doc="the task's weight", positive=True)

    def validate(self, model: RobotModel) -> None:
        """The joint must exist."""
        if self.joint >= model.nq:
            raise TaskSpecError(f"task {self.name!r}: joint {self.joint} does not exist ({model.nq} joints)")

    def evaluate(self, model: RobotModel, t: float) -> TaskValue:
        """h and dh/dq = -k (q_j - q_d) e_j; dh/dt = 0."""
        e = float(model.q[self.joint] - self.target)
        dh_dq = np.zeros(model.nq)
        dh_dq[self.joint] = -self.k * e
        return scalar(-0.5 * self.k * e * e, dh_dq)

    def drift(self, model: RobotModel, qd: np.ndarray, t: float) -> float:
        """d/dt (dh/dq qd) at zero joint acceleration: -k qd_j^2 (torque mode)."""
        return -self.k * float(qd[self.joint]) ** 2


# This checkout's esb (the interpreter running the tests), not whichever `esb` PATH finds first.
ESB = (sys.executable, "-m", "esb_supervisor")
UNTIL = 60.0  # [s of sim time]: lockstep runs faster than real time, and the `esb` calls take seconds
MAX_U = 0.2  # [rad/s] the joint velocity limit: the posture tasks alone would ask for up to 0.45
W1 = {"name": "w1", "type": "posture", "joint": 0, "target": 0.5, "k": 1.0}  # from DEFAULT_Q0's 0
W2 = {"name": "w2", "type": "posture", "joint": 3, "target": -0.4, "k": 2.0, "gain": 2.0}  # from DEFAULT_Q0's -1.3
SCENARIO = {
    "name": "posture",
    "tasks": [W1],
    "safety": [
        {
            "name": "joint_limits",
            "type": "joint_limits",
            "lower_deg": [-165, -115] * 3 + [-165],
            "upper_deg": [165, 115] * 3 + [165],
            "k": 4,
        },
        {"name": "slow", "type": "joint_velocity_limits", "max": [MAX_U] * 7},
    ],
    "timeline": [{"time": 0, "stack": "empty"}, {"time": 0.5, "stack": "w1"}],
    "until": UNTIL,
}


@dataclass
class Run:
    capture: Capture
    added: subprocess.CompletedProcess
    stacked: subprocess.CompletedProcess
    listing: subprocess.CompletedProcess
    output: str


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("task_type_plugin")
    path = tmp / "posture.yaml"
    path.write_text(json.dumps(SCENARIO))  # JSON is YAML
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    here = Path(__file__).resolve()
    env = service_env(endpoint)
    env["ESB_TASK_MODULES"] = here.stem
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(here.parent), env.get("PYTHONPATH", "")) if p)

    def esb(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([*ESB, *args, "--connect", endpoint], env=env, capture_output=True, text=True, timeout=60)

    up = Process(
        # --no-camera: no camera and no vision (the posture task does not look; the run is faster)
        [
            *(*ESB, "up", "--lockstep", "--no-camera", "--scenario", str(path), "--until", str(UNTIL), "--no-log"),
            "--connect",
            endpoint,
        ],
        env,
        tmp / "esb_up.log",
    )
    try:
        assert wait_for(lambda: "alive: router" in up.output() or up.popen.poll() is not None, 60), up.output()
        with Capture(endpoint) as capture:

            def w1_runs() -> bool:
                return up.popen.poll() is not None or any(
                    m.stack == "w1" and m.header.stamp > 1.0 for _, m in capture.statuses[-20:]
                )

            assert wait_for(w1_runs, 180, capture), up.output()[-3000:]
            added = esb("task", "add", "--json", json.dumps(W2))
            stacked = esb("stack", "set", "w1 < w2")
            listing = esb("task", "list")
            finished = wait_for(lambda: up.popen.poll() is not None, 400, capture, poll=0.02)
        assert finished, f"esb up did not finish:\n{up.output()[-3000:]}"
        assert up.popen.returncode == 0, up.output()[-3000:]
        output = up.output()
    finally:
        up.stop()
    return Run(capture, added, stacked, listing, output)


def test_the_new_type_is_added_over_esb_task_add_and_listed(run):
    assert run.added.returncode == 0, run.added.stderr
    assert "added task 'w2' (posture)" in run.added.stdout
    assert run.stacked.returncode == 0, run.stacked.stderr
    assert run.listing.returncode == 0, run.listing.stderr
    listing = json.loads(run.listing.stdout)
    assert listing["kinds"] == {
        "w1": "stability",
        "w2": "stability",
        "joint_limits": "safety",
        "slow": "limits",
        "arm_velocity_limits": "limits",
    }
    assert W2 in listing["tasks"] and {**W1, "gain": 1.0} in listing["tasks"]
    # the safety section (joint limits, the velocity limit) is the controller's start-up configuration, fixed
    assert sorted(listing["fixed"]) == ["arm_velocity_limits", "joint_limits", "slow"]
    added = [json.loads(e.detail)["name"] for _, e in run.capture.events if e.kind == pb.EVENT_KIND_TASK_ADDED]
    assert added == ["w1", "w2"]
    assert [e.stack for _, e in run.capture.events if e.kind == pb.EVENT_KIND_STACK] == ["empty", "w1", "w1 < w2"]


def test_the_controller_drives_both_joints_to_their_targets_within_the_velocity_limit(run):
    statuses = run.capture.statuses
    last = statuses[-1][1]
    assert last.stack == "w1 < w2" and last.qp_failures == 0 and not last.holding
    since = next(m.header.stamp for _, m in statuses if m.stack == "w1 < w2")
    print(f"w1 < w2 from t = {since:.2f} s to {last.header.stamp:.2f} s")
    for name in ("w1", "w2"):
        assert task_h(statuses, name)[-1] > -1e-4, name
    q = np.array(run.capture.states[-1][1].position)
    assert abs(q[0] - W1["target"]) < 0.01 and abs(q[3] - W2["target"]) < 0.01, q
    u = np.array([list(m.velocity) for _, m in statuses])
    assert np.abs(u).max() <= MAX_U + 1e-6
    assert np.abs(u).max() > 0.9 * MAX_U  # the limit was active: the tasks alone ask for more
