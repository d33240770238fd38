"""The `esb` system commands against a real Zenoh router and a stand-in controller peer."""

from __future__ import annotations

import json
import threading
import time

import pytest
from supervisor_support import StandInController, free_port, joint_state, peer_session, router_session

from esb_runtime import client, topics
from esb_runtime.topics import CYCLE_S
from esb_supervisor.cli import main

NO_CONTROLLER = "esb: error: no controller answered on esb/iiwa/controller/request within 2 s: is `esb up` running?"


@pytest.fixture
def endpoint():
    port = free_port()
    with router_session(port):
        yield f"tcp/127.0.0.1:{port}"


@pytest.fixture
def controller(endpoint):
    with peer_session(int(endpoint.rsplit(":", 1)[1])) as session:
        stand_in = StandInController(session)
        time.sleep(0.3)  # let the queryable's declaration reach the router
        yield stand_in
        stand_in.close()


def esb(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


class StatePublisher:
    """joint_state as the simulator numbers it (stamp = seq x 3 ms), the clock running `speed` times faster than
    wall time; published every 5 ms of wall time (a player keeps only the newest state anyway)."""

    def __init__(self, endpoint: str, speed: float = 1.0) -> None:
        self._endpoint, self._speed = endpoint, speed
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> StatePublisher:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        with peer_session(int(self._endpoint.rsplit(":", 1)[1])) as session:
            publisher = session.declare_publisher(topics.JOINT_STATE.key())
            start, seq = time.monotonic(), 0
            while not self._stop.wait(0.005):
                seq = max(seq + 1, round((time.monotonic() - start) * self._speed / CYCLE_S))
                stamp = seq * CYCLE_S
                publisher.put(joint_state(seq, stamp), attachment=topics.attachment(seq, stamp, time.time_ns()))
                if seq % 20 == 0:
                    publisher.put(b"\xff\x00 not a JointState")  # must be reported and skipped


def test_request_without_controller_says_what_to_do(endpoint):
    with peer_session(int(endpoint.rsplit(":", 1)[1])) as session, pytest.raises(client.NoReplyError) as exc:
        client.request(session, topics.controller_request_key(), "stack.show")
    assert f"esb: error: {exc.value}" == NO_CONTROLLER


def test_a_controller_that_does_not_answer_in_time_is_no_reply_not_a_failure(endpoint):
    # Zenoh ends a query unanswered at its timeout with an error reply of its own ("Timeout", no replier): that is
    # nobody answering, not the controller failing (CI: "controller ... failed to answer 'stack.show': Timeout").
    with peer_session(int(endpoint.rsplit(":", 1)[1])) as session:
        hung = session.declare_queryable(topics.controller_request_key(), lambda _query: time.sleep(1.5))
        time.sleep(0.3)  # let the queryable's declaration reach the router
        with pytest.raises(client.NoReplyError, match="no controller answered"):
            client.request(session, topics.controller_request_key(), "stack.show", timeout=0.5)
        hung.undeclare()


def test_stack_show_without_controller_is_one_line_and_nonzero(capsys, endpoint):
    code, out, err = esb(capsys, "stack", "show", "--connect", endpoint)
    assert code == 2 and out == ""
    assert err.strip() == NO_CONTROLLER


def test_task_and_stack_commands(capsys, endpoint, controller, tmp_path):
    spec = {"name": "p1", "type": "position", "frame": "ee", "target": [0.3, 0.2, 0.8], "k": 1.0}
    assert esb(capsys, "task", "add", "--json", json.dumps(spec), "--connect", endpoint)[0] == 0
    spec_file = tmp_path / "v.yaml"
    spec_file.write_text("{name: v, type: look_at, frame: camera, source: vision, desired: [0, 0, 1]}\n")
    assert esb(capsys, "task", "add", str(spec_file), "--connect", endpoint)[0] == 0
    code, out, _ = esb(capsys, "task", "list", "--connect", endpoint)
    assert code == 0 and {t["name"] for t in json.loads(out)} == {"p1", "v"}

    code, out, _ = esb(capsys, "stack", "set", "v < p1", "--connect", endpoint)
    assert code == 0 and controller.stack == "v < p1"
    code, out, _ = esb(capsys, "stack", "show", "--connect", endpoint)
    assert json.loads(out) == {"stack": "v < p1"}

    code, out, err = esb(capsys, "stack", "set", "p1 < z3", "--connect", endpoint)
    assert code == 2 and controller.stack == "v < p1"
    assert err.count("\n") == 1 and "rejected stack.set 'p1 < z3'" in err and "unknown task 'z3'" in err

    code, _, err = esb(capsys, "task", "remove", "nope", "--connect", endpoint)
    assert code == 2 and "unknown task 'nope'" in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "error"),
    [
        (["task", "add", "--json", "{name: p9, type: position}"], "--json: frame (task 'p9'): missing"),
        (["task", "add", "--json", "{oops"], "--json: not valid YAML/JSON"),
        (["task", "add", "/no/such/task.yaml"], "/no/such/task.yaml: cannot read"),
        (["scenario", "check", "/no/such/scenario.yaml"], "no such file"),
        (["topic", "echo", "no_such_topic"], "'no_such_topic' is not a known topic"),
        (["stack", "show", "--connect", "foo"], "cannot open a Zenoh session (connect foo): Endpoints must be"),
    ],
)
def test_user_errors_are_one_line(capsys, argv, error):
    code, _, err = esb(capsys, *argv)
    assert code == 2
    assert err.startswith("esb: error: ") and err.count("\n") == 1 and error in err


def test_topic_list_shows_the_table_and_live_keys(capsys, endpoint):
    with StatePublisher(endpoint):
        code, out, _ = esb(capsys, "topic", "list", "--connect", endpoint, "--wait", "1.0")
    assert code == 0
    rows = {line.split()[0]: line.split() for line in out.splitlines()[1:]}
    assert set(rows) == {t.name for t in topics.TOPICS}
    assert rows["joint_state"][1:4] == ["esb/iiwa/joint_state", "esb.JointState", "333.3"]
    assert rows["joint_state"][6] == "yes"
    assert rows["camera_image"][6] == "-"


def test_topic_echo_prints_json_lines_and_skips_malformed(capsys, endpoint):
    with StatePublisher(endpoint):
        code, out, err = esb(
            capsys, "topic", "echo", "joint_state", "-n", "60", "--timeout", "5", "--connect", endpoint
        )
    assert code == 0
    messages = [json.loads(line) for line in out.splitlines()]
    assert len(messages) == 60
    seqs = [int(m["header"]["seq"]) for m in messages]
    assert seqs == sorted(seqs) and len(messages[0]["position"]) == 7
    assert "dropped a malformed payload on esb/iiwa/joint_state" in err


def test_topic_echo_times_out_with_a_clear_error(capsys, endpoint):
    code, _, err = esb(
        capsys, "topic", "echo", "esb/iiwa/vision/tag", "-n", "1", "--timeout", "0.5", "--connect", endpoint
    )
    assert code == 2 and "no message on esb/iiwa/vision/tag within 0.5 s" in err


@pytest.mark.realtime
def test_topic_hz_measures_the_rate(capsys, endpoint):
    with StatePublisher(endpoint):
        time.sleep(0.3)
        code, out, _ = esb(capsys, "topic", "hz", "joint_state", "--window", "1", "-n", "2", "--connect", endpoint)
    assert code == 0
    lines = out.splitlines()
    assert len(lines) == 2
    rate = float(lines[-1].split(": ")[1].split(" Hz")[0])
    assert 50 < rate < 260  # published every 5 ms plus loop overhead; this checks it is measured, not speed


def test_scenario_run_plays_the_timeline_on_simulation_time(capsys, endpoint, controller):
    with StatePublisher(endpoint, speed=10.0):
        code, out, _ = esb(capsys, "scenario", "run", "paper_short", "--until", "10", "--connect", endpoint)
    assert code == 0
    added = [json.loads(arg)["name"] for cmd, arg in controller.requests if cmd == "task.add"]
    assert added == ["joint_limits", "p1", "p2", "z3", "v"]
    stacks = [arg for cmd, arg in controller.requests if cmd == "stack.set"]
    assert stacks == ["empty", "p1 < v", "p1 < z3 < v"]  # 17 s and later are past --until 10
    assert controller.stack == "p1 < z3 < v"
    assert "stack 'p1 < z3 < v': applied" in out and "finished (until 10 s)" in out

    # A second run replaces the tasks of the first instead of failing on duplicates.
    with StatePublisher(endpoint, speed=10.0):
        code, out, _ = esb(capsys, "scenario", "run", "paper_short", "--until", "2", "--connect", endpoint)
    assert code == 0 and "replaced task(s) from an earlier run" in out
    assert set(controller.tasks) == {"joint_limits", "p1", "p2", "z3", "v"}


def test_up_dry_run_prints_one_command_line_per_service(capsys):
    code, out, _ = esb(capsys, "up", "--dry-run", "--lockstep", "--no-log", "--connect", "tcp/127.0.0.1:17999")
    assert code == 0
    lines = {line.split()[0]: line for line in out.splitlines()}
    assert {"router", "simulator", "vision", "controller"} <= set(lines) and "recorder" not in lines
    assert "--listen tcp/127.0.0.1:17999" in lines["router"]
    assert "-m esb_simulator --config " in lines["simulator"] and lines["system"].endswith(
        "router tcp/127.0.0.1:17999; `esb config show -f` it once written)"
    )
    assert "paper.yaml until 110 s" in lines["scenario"]


def test_a_command_group_belongs_to_its_own_parser_however_often_one_is_built():
    """A parser built after an earlier one was freed may get the freed one's id: the command groups (`esb stack
    ...`) were looked up by id and the new parser found the old group, whose commands it added a second time
    (argparse: "conflicting subparser: show", in a CI run of tests calling main() repeatedly; 42 of 2000 builds
    here before the fix)."""
    import argparse

    from esb_runtime.commands import STACK_GROUP, command_group

    for _ in range(2000):
        sub = argparse.ArgumentParser().add_subparsers()
        group = command_group(sub, *STACK_GROUP)
        group.add_parser("show")  # argparse.ArgumentError if the group was another parser's
        assert command_group(sub, *STACK_GROUP) is group
        del sub, group
