"""The simulated robot as the controller sees it: watchdog + physics, one cycle per command slot.

No transport and no clock here: the service decides when a cycle runs (realtime or lockstep) and
passes the command received for it; identical command sequences give identical state sequences.
"""

from __future__ import annotations

import numpy as np

from esb_robots import obstacle_geoms
from esb_robots.arm import Arm
from esb_robots.catalog import load_arm
from esb_robots.scene_targets import TaskTargets
from esb_runtime.command_check import CommandLimits
from esb_runtime.modes import Mode
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.robot_status import joint_mode
from esb_runtime.watchdog import DEFAULT_TIMEOUT_CYCLES, Watchdog
from esb_simulator.physics import Simulation, Snapshot


class SimulatedRobot:
    """One arm (default: the iiwa 7) behind its watchdog, which checks commands against the arm's limits."""

    def __init__(
        self,
        q0: np.ndarray,
        watchdog_cycles: int = DEFAULT_TIMEOUT_CYCLES,
        lockstep: bool = False,
        mode: Mode = Mode.VELOCITY,
        arm: Arm | None = None,
    ):
        self.arm = arm or load_arm()
        self.physics = Simulation(np.asarray(q0, dtype=float), arm=self.arm)
        self.watchdog = Watchdog(self.physics.q, watchdog_cycles, limits=CommandLimits.for_arm(self.arm), mode=mode)
        self.lockstep = lockstep
        self.mode = mode
        self.seq = 1  # seq of the latest state; the controller answers it
        # the world's obstacles the camera shows (visual only: esb_robots.obstacle_geoms), from the start-up
        # configuration and the controller's events (the service's)
        self.world = TaskTargets()

    def cycle(self, command: pb.JointCommand | None) -> None:
        """Advance one 3 ms cycle with the command received since the last state (None: nothing new)."""
        setpoint = self.watchdog.step(self.seq, self.physics.q, command)
        self.physics.step(setpoint)
        self.seq += 1

    def joint_state(self, wall_ns: int = 0) -> pb.JointState:
        wd = self.watchdog
        data = self.physics.data  # lists, not arrays: protobuf fills a repeated field from a list in half the time
        msg = pb.JointState(
            names=self.arm.joint_names,
            position=data.qpos.tolist(),
            velocity=data.qvel.tolist(),
            effort=np.asarray(self.physics.effort).tolist(),
            position_desired=np.asarray(wd.setpoint.q_d).tolist(),
            holding=wd.holding,
            last_command_seq=wd.last_command_seq,
        )
        msg.header.seq = self.seq
        msg.header.stamp = self.physics.time
        msg.header.wall_ns = wall_ns
        return msg

    def robot_status(self, camera_every: int, wall_ns: int = 0) -> pb.RobotStatus:
        """The low-rate status of the latest state (esb_runtime.robot_status): mode, hold, counts, camera."""
        wd = self.watchdog
        msg = pb.RobotStatus(
            mode=joint_mode(self.mode),
            lockstep=self.lockstep,
            holding=wd.holding,
            hold_reason=wd.hold_reason,
            state=wd.state.value,
            wrong_mode_commands=wd.wrong_mode_commands,
            rejected_commands=wd.rejected_commands,
            camera_every=camera_every,
        )
        msg.header.seq, msg.header.stamp, msg.header.wall_ns = self.seq, self.physics.time, wall_ns
        return msg

    def snapshot(self) -> Snapshot:
        """The instant a camera frame shows: the arm, and the obstacles where they are at its sim time."""
        snapshot = self.physics.snapshot(self.seq)
        obstacles = self.world.obstacles
        if not obstacles:
            return snapshot
        return Snapshot(snapshot.seq, snapshot.stamp, snapshot.qpos, obstacle_geoms.pack(obstacles, snapshot.stamp))
