"""The controller process's warm-up: what its first cycles pay once, paid before the simulator's first state.

A fresh process's first control cycles are many times slower than the others (first calls into numpy,
pinocchio, OSQP and protobuf, caches and memory touched for the first time): enough, a few of them in a row,
for the simulator's watchdog to hold the robot right at the start. So the service runs WARM_UP_CYCLES cycles
first on a controller of its own configuration (built for this and dropped after: the real controller, its
QPs and its state stay untouched, and a lockstep run stays the same run), at the arm's start pose, with every
stability task it has in one stack, through the whole path of a state: decoding, the cycle, the command and the
status serialised.
"""

from __future__ import annotations

import numpy as np

from esb_controller.config import ControllerServiceConfig
from esb_controller.cycle import ControlCycle
from esb_core.controller import EsbController
from esb_core.stack import Stack
from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.topics import CYCLE_S

WARM_UP_CYCLES = 20


def warm_up(controller: EsbController, config: ControllerServiceConfig, cycles: int = WARM_UP_CYCLES) -> None:
    """Run `cycles` cycles on `controller` (a throwaway of the service's configuration) at config.arm's q0."""
    controller.set_stack(Stack(tuple(controller.tasks)), 0.0)
    cycle = ControlCycle(controller, config)
    q0 = np.asarray(config.arm.q0, float).tolist()
    for k in range(1, cycles + 1):
        state = pb.JointState(position=q0, velocity=[0.0] * len(q0))
        state.header.seq, state.header.stamp = k, (k - 1) * CYCLE_S
        out = cycle.on_state(topics.decode(topics.JOINT_STATE, state.SerializeToString()))
        out.command.SerializeToString()
        out.status.SerializeToString()
