"""MuJoCo physics of the scene under the FRI-like torque law: one call advances one 3 ms cycle."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from esb_robots.arm import Arm
from esb_robots.catalog import load_arm
from esb_robots.mujoco_scene import scene_model
from esb_runtime.fri import PAPER_GAINS, FriGains, JointGuard, guarded_fri_torque, guarded_torque
from esb_runtime.topics import CYCLE_S
from esb_runtime.watchdog import Setpoint


@dataclass(frozen=True)
class Snapshot:
    """What a camera frame needs from one instant of the simulation."""

    seq: int
    stamp: float
    qpos: np.ndarray
    obstacles: np.ndarray | None = None  # the world's obstacles then, as esb_robots.obstacle_geoms rows; None: none


class Simulation:
    """The arm's MuJoCo scene (esb_robots.mujoco_scene) stepped by the FRI-like law; `arm` defaults to the iiwa 7,
    `guard` to the joint guard at the arm's own limits."""

    def __init__(
        self,
        q0: np.ndarray,
        cycle_s: float = CYCLE_S,
        gains: FriGains = PAPER_GAINS,
        guard: JointGuard | None = None,
        arm: Arm | None = None,
    ) -> None:
        self.arm = arm or load_arm()
        self.model = scene_model(self.arm)
        self.data = mujoco.MjData(self.model)
        self.substeps = round(cycle_s / self.model.opt.timestep)
        if self.substeps < 1 or abs(self.substeps * self.model.opt.timestep - cycle_s) > 1e-12:
            raise ValueError(f"cycle {cycle_s} s is not a multiple of the physics step {self.model.opt.timestep} s")
        self.gains = gains
        self.guard = guard or JointGuard.for_arm(self.arm)
        self.torque_limits = np.array(self.arm.torque_limits, float)
        self.guard_steps = 0  # physics steps in which the joint guard acted (esb_runtime.fri)
        self._base = int(self.model.body_rootid[self.model.jnt_bodyid[0]])  # the arm's base, a child of the world
        self._jac = np.zeros((3, self.model.nv))
        # Read once: each attribute access through the bindings builds a new array object, every physics step.
        self._mass = float(self.model.body_subtreemass[self._base])
        self._g = self.model.opt.gravity.copy()
        self._qpos, self._qvel, self._bias, self._ctrl = (
            self.data.qpos,
            self.data.qvel,
            self.data.qfrc_bias,
            self.data.ctrl,
        )
        self.data.qpos[:] = q0
        mujoco.mj_forward(self.model, self.data)
        self.effort = self.gravity()

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos.copy()

    @property
    def qdot(self) -> np.ndarray:
        return self.data.qvel.copy()

    def gravity(self) -> np.ndarray:
        """g(q): the joint torques that hold the robot against gravity (from the current kinematics)."""
        mujoco.mj_jacSubtreeCom(self.model, self.data, self._jac, self._base)
        return -self._mass * self._jac.T @ self._g

    def _mul_inertia(self, accel: np.ndarray) -> np.ndarray:
        """M(q) accel [Nm] for a joint acceleration [rad/s^2], M from the current step's kinematics."""
        out = np.zeros(self.model.nv)
        mujoco.mj_mulM(self.model, self.data, out, accel)
        return out

    def _solve_inertia(self, tau: np.ndarray) -> np.ndarray:
        """M(q)^-1 tau [rad/s^2] for a joint torque [Nm], from the current step's factorised M (mj_step1)."""
        out = np.zeros(self.model.nv)
        mujoco.mj_solveM(self.model, self.data, out.reshape(1, -1), tau.reshape(1, -1))
        return out

    def step(self, setpoint: Setpoint) -> None:
        """One cycle: the torque law is evaluated at every physics step with the same setpoint (torque mode:
        the setpoint's torque on top of gravity compensation, fri.guarded_torque)."""
        tau = self.effort  # replaced by the last step's torque: substeps >= 1 (__init__)
        model, data, tau_c = self.model, self.data, setpoint.torque
        for _ in range(self.substeps):
            mujoco.mj_step1(model, data)  # kinematics of the current state
            if tau_c is None:
                tau, guarded = guarded_fri_torque(
                    setpoint.u,
                    setpoint.q_d,
                    self._qpos,
                    self._qvel,
                    self.gravity(),
                    self._bias,
                    self._mul_inertia,
                    self.torque_limits,
                    self.guard,
                    self.gains,
                )
            else:
                tau, guarded = guarded_torque(
                    tau_c,
                    self._qpos,
                    self._qvel,
                    self.gravity(),
                    self._bias,
                    self._mul_inertia,
                    self._solve_inertia,
                    self.torque_limits,
                    self.guard,
                )
            self.guard_steps += guarded
            self._ctrl[:] = tau
            mujoco.mj_step2(model, data)
        self.effort = tau

    def snapshot(self, seq: int) -> Snapshot:
        return Snapshot(seq, self.time, self.data.qpos.copy())
