"""The simulator as a real process on loopback, driven over Zenoh in lockstep: handshake, watchdog, re-arm, and
the robot protecting itself (its own limits, no single message freezing it)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zenoh

from esb_robots import iiwa7 as iiwa
from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import make_request
from esb_runtime.session import SessionConfig, declare_publisher, open_session

pytestmark = pytest.mark.integration

PORT = 17893
ROUTER = f"tcp/127.0.0.1:{PORT}"
TIMEOUT_S = 0.3  # lockstep wait per cycle
WATCHDOG = 3  # cycles


class Client:
    """Plays the controller: reads every state, answers it (or not), asks for re-arm."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self.states = session.declare_subscriber(topics.JOINT_STATE.key(), zenoh.handlers.FifoChannel(1024))
        self.status = session.declare_subscriber(topics.service_status_key("simulator"), zenoh.handlers.RingChannel(1))
        self.robot = session.declare_subscriber(topics.ROBOT_STATUS.key(), zenoh.handlers.FifoChannel(1024))
        self.last_robot: pb.RobotStatus | None = None
        self.pub = declare_publisher(session, topics.JOINT_COMMAND, topics.JOINT_COMMAND.key())
        self.seq = 0
        self.last: pb.JointState | None = None

    def next_state(self, timeout: float = 5.0) -> pb.JointState | None:
        deadline = time.monotonic() + timeout
        while True:
            sample = self.states.try_recv()
            if sample is not None:
                self.last = topics.decode(topics.JOINT_STATE, sample.payload.to_bytes())
                return self.last
            if time.monotonic() >= deadline:
                return None
            time.sleep(0.0005)

    def robot_status(self, timeout: float = 0.2) -> pb.RobotStatus | None:
        """The robot's latest RobotStatus (robot/status: at once on a change, published just after its state)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline or self.last_robot is None:
            sample = self.robot.try_recv()
            if sample is not None:
                self.last_robot = topics.decode(topics.ROBOT_STATUS, sample.payload.to_bytes())
            elif time.monotonic() >= deadline + 5.0:
                break
            else:
                time.sleep(0.001)
        return self.last_robot

    def latest_state(self) -> pb.JointState:
        """The newest state received so far, without waiting for another one."""
        while self.next_state(timeout=0.0) is not None:
            pass
        assert self.last is not None
        return self.last

    def answer(self, state: pb.JointState, u: float | list[float] = 0.0) -> None:
        u = np.broadcast_to(np.asarray(u, dtype=float), (7,))
        self.send(
            pb.JointCommand(
                state_seq=state.header.seq,
                velocity=pb.VelocityCommand(u=u, q_d=np.array(state.position_desired) + u * 0.003),
            ),
            state.header.stamp,
        )

    def send(self, cmd: pb.JointCommand, stamp: float = 0.0) -> None:
        """Publish any command, as it is (with the next header.seq)."""
        self.seq += 1
        cmd.header.seq = self.seq
        self.pub.put(cmd.SerializeToString(), attachment=topics.attachment(self.seq, stamp, 0))

    def request(self, command: str) -> pb.Reply:
        payload = make_request(command).SerializeToString()
        for reply in self.session.get(topics.simulator_request_key(), payload=payload, timeout=5.0):
            return pb.Reply.FromString(reply.ok.payload.to_bytes())
        raise AssertionError(f"no reply to {command}")

    def counters(self) -> dict[str, float]:
        return dict(self.service_status().counters)

    def service_status(self) -> pb.ServiceStatus:
        """The next simulator status (published twice a second)."""
        deadline = time.monotonic() + 3.0
        sample = None
        while sample is None and time.monotonic() < deadline:
            sample = self.status.try_recv()
            time.sleep(0.01)
        assert sample is not None, "no simulator status"
        return topics.decode(topics.SERVICE_STATUS, sample.payload.to_bytes())

    def fresh_counters(self) -> dict[str, float]:
        """Counters from a status published after this call (the ring may hold an older one)."""
        self.status.try_recv()
        time.sleep(0.6)
        return self.counters()


@pytest.fixture(scope="module")
def client():
    router = open_session(SessionConfig(mode="router", listen=[ROUTER], connect=[]))
    env = dict(os.environ)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "esb_simulator",
            "--connect",
            ROUTER,
            "--robot",
            "iiwa",
            "--lockstep",
            "--lockstep-timeout",
            str(TIMEOUT_S),
            "--watchdog-cycles",
            str(WATCHDOG),
            "--camera-hz",
            "10",
        ],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    session = open_session(SessionConfig(connect=[ROUTER]))
    try:
        c = Client(session)
        assert c.next_state(timeout=20.0) is not None, "the simulator published no state"
        yield c
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0, proc.stderr.read()  # clean shutdown on SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
        session.close()
        router.close()


def drive(c: Client, cycles: int, u: float | list[float] = 0.0) -> list[pb.JointState]:
    """Answer each state as it comes; return the states seen."""
    state = c.latest_state()
    seen = []
    for _ in range(cycles):
        c.answer(state, u)
        state = c.next_state()
        assert state is not None
        seen.append(state)
    return seen


def test_lockstep_watchdog_rejection_and_rearm(client):
    c = client
    # (a) a state is followed by the next one only once answered (or after the lockstep timeout)
    state = c.latest_state()
    assert c.next_state(timeout=TIMEOUT_S / 2) is None
    c.answer(state, 0.1)
    nxt = c.next_state(timeout=TIMEOUT_S / 2)
    assert nxt is not None and nxt.header.seq == state.header.seq + 1 and nxt.last_command_seq == c.seq
    states = drive(c, 60, [0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    assert [s.header.seq for s in states] == list(range(nxt.header.seq + 1, nxt.header.seq + 61))
    assert all(s.last_command_seq == c.seq - 59 + i for i, s in enumerate(states))
    # Each state says which state the command it applied answered, and that command's round trip: from
    # the answered state's publication (its wall_ns) to the command's arrival at the simulator.
    assert all(s.command_state_seq == s.header.seq - 1 for s in states)
    assert all(0 < s.command_latency_us < TIMEOUT_S * 1e6 for s in states)
    assert states[-1].position[3] - states[0].position[3] > 0.03 and not states[-1].holding
    robot = c.robot_status(timeout=0.0)  # the first, and those since (lockstep; a camera frame every 33)
    assert robot is not None and robot.lockstep and robot.mode == pb.JOINT_MODE_VELOCITY and robot.camera_every == 33

    # (b) no more commands: it holds within the watchdog time and q stays put
    for _ in range(WATCHDOG + 2):
        state = c.next_state(timeout=TIMEOUT_S * 3)
        assert state is not None
    robot = c.robot_status()  # a hold is published at once, just after the state that holds first
    assert state.holding and robot is not None and robot.holding and "no fresh command" in robot.hold_reason
    held = np.array(state.position)
    for _ in range(3):
        state = c.next_state(timeout=TIMEOUT_S * 3)
    assert state.holding
    np.testing.assert_allclose(state.position, held, atol=1e-3)
    # ... and the hold clears itself when fresh good commands come again (no re-arm)
    resumed = drive(c, 30, [0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert not resumed[0].holding and resumed[-1].position[1] - resumed[0].position[1] > 0.01

    # (d) an operator's hold: commands are ignored until the operator re-arms
    reply = c.request("hold")
    assert reply.ok, reply.error
    later = drive(c, 80, 0.5)
    robot = c.robot_status()
    assert all(s.holding for s in later) and robot is not None and "operator hold" in robot.hold_reason
    assert all(s.position_desired == later[0].position_desired for s in later)
    # it brakes from 0.3 rad/s onto the held q_d; u = 0.5 rad/s would have moved every joint by 0.12 rad
    np.testing.assert_allclose(later[-1].position, later[0].position, atol=0.01)
    reply = c.request("rearm")
    assert reply.ok, reply.error
    assert json.loads(reply.result)["released"].startswith("operator hold")
    resumed = drive(c, 30, [0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert not resumed[-1].holding and resumed[-1].position[1] - resumed[0].position[1] > 0.01
    assert c.request("rearm").ok  # nothing to re-arm: still fine, and nothing changes
    assert not drive(c, 2)[-1].holding

    # (c) a NaN command is rejected and dropped: the command in force stays, no hold
    rejected_before = c.counters()["rejected_commands"]
    state = c.latest_state()
    c.answer(state, float("nan"))
    state = c.next_state()
    assert not state.holding and state.last_command_seq == c.seq - 1
    assert not c.request("task.list").ok  # a controller command: not the simulator's
    c.pub.put(b"\xff\x00 not a protobuf")
    time.sleep(0.8)  # status goes out twice a second; meanwhile no commands, so the watchdog holds
    status = c.service_status()
    counters = dict(status.counters)
    assert "NaN" in status.message
    assert counters["rejected_commands"] == rejected_before + 1
    assert counters["dropped_messages"] >= 1 and counters["holds"] >= 2 and counters["camera_frames"] > 0
    assert not drive(c, 5)[-1].holding  # good commands again: running, no operator action


L = iiwa.POSITION_LIMITS
V = iiwa.VELOCITY_LIMITS


def start_running(c: Client) -> None:
    """Set-up of each test below, whatever the one before left: no hold, good commands flowing."""
    c.request("rearm")
    assert not drive(c, 5)[-1].holding


def limits_seen(states: list[pb.JointState]) -> tuple[int, float]:
    """States with a joint beyond its position limit, and the largest |qdot_i| / limit_i."""
    q = np.abs([list(s.position) for s in states])
    qdot = np.abs([list(s.velocity) for s in states])
    return int(np.any(q > L, axis=1).sum()), float((qdot / V).max())


def test_the_testers_commands_are_rejected_and_never_move_the_robot_past_its_limits(client):
    """q_d = 2.6 rad on joints 2 and 4 and u = 3 rad/s, each answering the current state (found against
    `esb up`: joint speeds reached 4.6 rad/s and joints 2 and 4 121.3 deg, 592 states beyond the limit)."""
    c = client
    start_running(c)
    before = c.counters()
    rejected_before = before["rejected_commands"]
    state = c.latest_state()
    seen = []
    for _ in range(200):
        q_d = np.array(state.position)
        q_d[[1, 3]] = 2.6
        c.send(pb.JointCommand(state_seq=state.header.seq, velocity=pb.VelocityCommand(u=[3.0] * 7, q_d=q_d)))
        state = c.next_state()
        assert state is not None
        seen.append(state)
    beyond, speed = limits_seen(seen)
    assert beyond == 0 and speed <= 1.0
    robot = c.robot_status()
    assert (
        seen[-1].holding and robot is not None and "q_d beyond the robot's limit: joint2 2.600 rad" in robot.hold_reason
    )
    counters = c.fresh_counters()
    assert counters["rejected_commands"] >= rejected_before + 200
    assert counters["guard_steps"] == before["guard_steps"]  # refused, so never even near a limit
    print(
        f"tester's commands: {beyond} states beyond the limits, max |qdot|/limit {speed:.3f}, "
        f"{counters['rejected_commands'] - rejected_before:.0f} rejected"
    )
    assert not drive(c, 5)[-1].holding  # good commands again: running, no operator action


@pytest.mark.parametrize("kind", ["nan", "wrong_length", "future_state", "stale", "beyond_limit", "hold"])
def test_a_single_bad_command_never_needs_an_operator(client, kind):
    c = client
    start_running(c)
    rejected_before = c.counters()["rejected_commands"]
    state = c.latest_state()
    seq, q_d = state.header.seq, list(state.position_desired)
    bad = {
        "nan": pb.JointCommand(state_seq=seq, velocity=pb.VelocityCommand(u=[float("nan")] * 7, q_d=q_d)),
        "wrong_length": pb.JointCommand(state_seq=seq, velocity=pb.VelocityCommand(u=[0.0] * 6, q_d=q_d)),
        "future_state": pb.JointCommand(state_seq=2**63, velocity=pb.VelocityCommand(u=[0.0] * 7, q_d=q_d)),
        "stale": pb.JointCommand(state_seq=seq - 2 * WATCHDOG, velocity=pb.VelocityCommand(u=[0.0] * 7, q_d=q_d)),
        "beyond_limit": pb.JointCommand(state_seq=seq, velocity=pb.VelocityCommand(u=[0.0] * 7, q_d=[2.6] * 7)),
        "hold": pb.JointCommand(state_seq=seq, hold=True, reason="test"),
    }[kind]
    c.send(bad)
    after = c.next_state()  # lockstep: at once when it answers this state, else after the lockstep timeout
    assert after is not None and after.holding == (kind == "hold")
    if kind == "hold":
        robot = c.robot_status()
        assert robot is not None and "controller asked to hold: test" in robot.hold_reason
    states = drive(c, 10)
    assert not any(s.holding for s in states)
    assert c.fresh_counters()["rejected_commands"] == rejected_before + (kind != "hold")


def test_a_setpoint_just_inside_the_limits_at_full_speed_stops_the_robot_short_of_them(client):
    """Commands the check cannot refuse (q_d a hair inside the limits of joints 2 and 4, u just under their
    speed limits, the other joints sent towards their limits too): the joint guard stops every joint
    before its limit and below its speed limit."""
    c = client
    start_running(c)
    rejected_before = c.counters()["rejected_commands"]
    state = c.latest_state()
    seen = []
    sign = np.array([1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0])
    for _ in range(700):
        c.send(
            pb.JointCommand(
                state_seq=state.header.seq, velocity=pb.VelocityCommand(u=0.999 * V * sign, q_d=(L - 1e-4) * sign)
            )
        )
        state = c.next_state()
        assert state is not None and not state.holding
        seen.append(state)
    beyond, speed = limits_seen(seen)
    print(f"inside-the-limits commands: {beyond} states beyond the limits, max |qdot|/limit {speed:.3f}")
    assert beyond == 0 and speed <= 1.0
    assert np.abs(seen[-1].position[1] - L[1]) < np.deg2rad(1.5)  # it did get there
    counters = c.fresh_counters()
    assert counters["rejected_commands"] == rejected_before and counters["guard_steps"] > 0
