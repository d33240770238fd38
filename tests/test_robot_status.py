"""The narrow contract's low-rate half: the robot's status (esb.RobotStatus) goes out at once on a change and about
twice a second of the robot's clock otherwise, and the camera frames follow a schedule both sides derive from the
system file (esb_runtime.frames) instead of a flag in every JointState."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from esb_config.models import CameraSettings
from esb_controller.config import ControllerServiceConfig
from esb_robots import iiwa7
from esb_runtime import decode, frames, topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.robot_status import PERIOD_S, RobotStatusPublisher
from esb_simulator.robot import SimulatedRobot
from esb_simulator.service import SimulatorConfig


def _status(seq: int, holding: bool = False, reason: str = "") -> pb.RobotStatus:
    msg = pb.RobotStatus(mode=pb.JOINT_MODE_VELOCITY, holding=holding, hold_reason=reason)
    msg.header.seq, msg.header.stamp, msg.header.wall_ns = seq, seq * topics.CYCLE_S, seq  # wall_ns differs always
    return msg


def test_published_at_once_on_a_change_and_every_half_second_of_robot_time_otherwise():
    sent: list[pb.RobotStatus] = []
    publisher = RobotStatusPublisher(sent.append)
    per_period = round(PERIOD_S / topics.CYCLE_S)  # 167 cycles
    for seq in range(1, 1001):
        holding = 400 <= seq < 410
        publisher.offer(_status(seq, holding, "no fresh command for 5 cycles" if holding else ""))
    seqs = [m.header.seq for m in sent]
    assert seqs[:3] == [1, 1 + per_period, 1 + 2 * per_period]
    assert 400 in seqs and 410 in seqs  # the hold and its end, at the states they began at
    assert all(b - a <= per_period for a, b in itertools.pairwise(seqs))
    assert len(sent) == len(set(seqs)) < 12


def test_the_controller_and_the_simulator_read_the_same_frame_schedule():
    for rate in (30.0, 10.0, 333.0):
        sim = SimulatorConfig(camera_hz=rate)
        ctrl = ControllerServiceConfig(camera_every=frames.camera_every(rate))
        assert sim.camera_every == ctrl.camera_every
    assert ControllerServiceConfig().camera_every == SimulatorConfig().camera_every == 11
    assert frames.camera_every(CameraSettings().rate_hz) == 11 and frames.camera_every(0.0) == 0
    assert [s for s in range(1, 40) if frames.is_frame(s, 11)] == [11, 22, 33]
    assert not any(frames.is_frame(s, 0) for s in range(1, 40))


def test_the_simulated_robot_s_status_carries_what_the_joint_state_no_longer_does():
    robot = SimulatedRobot(np.array(iiwa7.DEFAULT_Q0), lockstep=True)
    state, status = robot.joint_state(), robot.robot_status(camera_every=11)
    assert {f.name for f, _ in state.ListFields()} <= {
        "header", "names", "position", "velocity", "effort", "position_desired", "holding", "last_command_seq",
    }  # fmt: skip
    assert status.lockstep and status.mode == pb.JOINT_MODE_VELOCITY and status.state == "waiting"
    assert status.camera_every == 11 and status.header.seq == state.header.seq


@pytest.mark.parametrize("mode", [3, 99, -1])
def test_an_unknown_mode_is_rejected_at_the_boundary(mode: int):
    msg = _status(5)
    assert decode.receive(topics.ROBOT_STATUS, msg.SerializeToString()).mode == pb.JOINT_MODE_VELOCITY
    msg.mode = mode  # type: ignore[assignment]  # an open enum: any int32 parses
    with pytest.raises(decode.Rejected, match="mode is"):
        decode.receive(topics.ROBOT_STATUS, msg.SerializeToString())
