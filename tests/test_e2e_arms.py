"""Every shipped arm runs the whole stack: its default scenario (the paper's experiment in its workspace) played by
`esb up --model NAME --in-process --no-camera` (simulator, controller, player and recorder stepped as a lockstep
run steps them, in one process: the same recording as `esb up --lockstep`'s, tests/test_inprocess_identical.py),
judged from the recording; and so does a user's own URDF (`--model FILE --ee-frame ...`). The iiwa 7's runs are
tests/test_e2e_paper.py and its neighbours.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from e2e_system import hard_switch_jump, in_process_env, in_process_up, log_info_json, play, recorded, service_env

import esb_robots
from esb_core.models.pinocchio_model import PinocchioModel
from esb_robots.catalog import SHIPPED, load_arm
from esb_robots.pinocchio_arm import arm_model
from esb_runtime import topics

pytestmark = [pytest.mark.integration, pytest.mark.slow]

# The FR3's scenario has no look-at task (no camera on that arm): tests/test_franka_e2e.py runs it, over franka-sim.
ARMS = [name for name in SHIPPED if name not in ("iiwa7", "fr3")]
UNTIL = 33.0  # the default scenarios' whole timeline
TOP_H_TOL = 1e-2  # the bound on the top task's |h| at each segment's end
STACKS = ["empty", "p1 < v", "p1 < z3 < v", "p1 < p2 < v", "p2 < p1 < v"]


OWN = "own-urdf"  # a user's own description: a copy of the UR5's URDF, with a scenario that names no model


def _own_arm(tmp) -> tuple[list[str], object, str, dict[str, str]]:
    """A copy of example-robot-data's UR5 URDF in a folder of its own (package:// meshes still found) and
    paper_ur5.yaml without its model line: what a lab brings. Starts at the UR5's q0 (the system file's
    robots[0].start_pose)."""
    ur5 = load_arm("ur5")
    urdf = tmp / "my_arm" / "my_arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(ur5.description.read_text())
    scenario_file = tmp / "my_arm.yaml"
    text = esb_robots.scenario_path("paper_ur5").read_text()
    scenario_file.write_text("\n".join(line for line in text.splitlines() if not line.startswith("model:")))
    system = tmp / "system.json"
    system.write_text(json.dumps({"robots": [{"start_pose": [float(v) for v in ur5.q0]}]}))
    flags = ["-f", str(system), "--model", str(urdf), "--ee-frame", "tool0", "--camera-frame", "tool0"]
    return flags, load_arm(urdf, "tool0", "tool0"), str(scenario_file), {}


def _arm_run(tmp, name: str) -> dict:
    """One arm's in-process run of its default scenario, and what the tests read of its log."""
    log = tmp / f"{name}.mcap"
    if name == OWN:
        flags, arm, scenario_name, extra_env = _own_arm(tmp)
    else:
        flags, arm, scenario_name, extra_env = ["--model", name], load_arm(name), SHIPPED[name].default_scenario, {}
    play(
        in_process_up(scenario_name, UNTIL, log, *flags, "--no-camera"),
        {**in_process_env(), **extra_env},
        tmp / "up",
    )
    messages = recorded(log, arm.robot_key, topics.CONTROLLER_STATUS, topics.JOINT_STATE, topics.TRUE_TAG)
    return {
        "log": log,
        "arm": arm,
        "scenario": scenario_name,
        "model": arm.name if name != OWN else str(arm.description),
        "info": log_info_json(log),
        "statuses": messages[topics.CONTROLLER_STATUS.name],
        "states": messages[topics.JOINT_STATE.name],
        "tags": messages[topics.TRUE_TAG.name],
    }


@pytest.fixture(scope="module")
def arm_runs(tmp_path_factory) -> dict:
    """Every arm's run, two at a time (one per core: each is a lockstep run in one process, deterministic), or
    the exception it ended in."""
    names = [*ARMS, OWN]
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(_arm_run, tmp_path_factory.mktemp(name), name) for name in names}
    return {name: future.exception() or future.result() for name, future in futures.items()}


@pytest.fixture(params=[*ARMS, OWN])
def arm_run(request, arm_runs) -> dict:
    run = arm_runs[request.param]
    if isinstance(run, BaseException):
        raise run
    return run


def test_the_run_is_the_arm_s_own_under_its_key_namespace(arm_run):
    arm, info, states = arm_run["arm"], arm_run["info"], arm_run["states"]
    assert info["model"] == arm_run["model"] and info["robot"] == arm.robot_key
    assert tuple(info["joints"]) == arm.joint_names and len(states[-1].position) == arm.nv
    assert [s["stack"] for s in info["segments"]] == STACKS
    assert len(states) >= UNTIL / 0.003 - 10  # every cycle recorded


def test_no_hold_and_no_refused_command(arm_run):
    info, states = arm_run["info"], arm_run["states"]
    assert info["cycles"]["holds"] == [] and not any(s.holding for s in states)
    assert info["cycles"]["lost_states"] == 0


def test_the_top_task_of_every_stack_reaches_its_set_by_the_segment_s_end(arm_run):
    for segment in arm_run["info"]["segments"][1:]:
        top = segment["top_task"]
        assert abs(segment["h_end"][top]) <= TOP_H_TOL, (segment["stack"], top, segment["h_end"])


def test_no_joint_leaves_the_arm_s_limits_nor_the_scenario_s(arm_run):
    arm, states = arm_run["arm"], arm_run["states"]
    q = np.array([s.position for s in states])
    assert (q > arm.lower).all() and (q < arm.upper).all()
    qdot = np.array([s.velocity for s in states])
    assert (np.abs(qdot) < arm.velocity_limits).all()
    assert all(segment["min_safety_h"] > 0 for segment in arm_run["info"]["segments"])  # its joint_limits task


def test_the_command_is_continuous_through_the_transitions(arm_run):
    """Each blend (Prop. 7) spreads what a hard switch would do in one cycle: its largest per-cycle change of u is
    under half that jump. (Outside the blends u changes by 1e-3 rad/s a cycle or less: the blends are where it
    changes most, on every arm and on the iiwa, so "no more than twice the largest change outside" cannot hold in
    velocity mode; the torque-mode test of tests/test_e2e_torque_mode.py checks that form.)"""
    statuses, segments = arm_run["statuses"], arm_run["info"]["segments"]
    t = np.array([s.header.stamp for s in statuses])
    u = np.array([s.velocity for s in statuses])
    step = np.abs(np.diff(u, axis=0)).max(axis=1)  # the largest per-cycle change of any joint [rad/s]
    model = PinocchioModel(arm_model(arm_run["arm"]))
    for previous, segment in itertools.pairwise(segments):
        start = segment["start"]
        window = (t[1:] >= start) & (t[1:] <= start + 1.5)
        largest = step[window].max()
        jump = hard_switch_jump(
            model, arm_run["scenario"], arm_run["states"], arm_run["tags"], start, previous["stack"], segment["stack"]
        )
        print(f"{previous['stack']} -> {segment['stack']}: largest step {largest:.4f} rad/s, hard switch {jump:.4f}")
        assert largest < 0.5 * jump, (segment["stack"], largest, jump)


def test_stack_analyze_reads_the_arm_from_the_log(arm_run):
    """`esb stack analyze --log` builds the arm the log names (its recorder's metadata), not the system file's: in
    the conflicting stack p1 < p2 < v, p2 yields to p1. A user's description is not in the catalog: the system
    file (--config) names it then, as for every esb command."""
    env = service_env("tcp/127.0.0.1:1")
    command = ["stack", "analyze", "--log", str(arm_run["log"]), "--at", "24", "--scenario", arm_run["scenario"]]
    if arm_run["arm"].name not in SHIPPED:
        system = arm_run["log"].with_name("own-arm-system.json")
        own = {"model": str(arm_run["arm"].description), "ee_frame": "tool0", "camera_frame": "tool0"}
        system.write_text(json.dumps({"robots": [{**own, "scenario": arm_run["scenario"]}]}))
        command += ["--config", str(system)]
    out = subprocess.run([sys.executable, "-m", "esb_supervisor", *command], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("stack p1 < p2 < v") and "p2 yields" in out.stdout, out.stdout
