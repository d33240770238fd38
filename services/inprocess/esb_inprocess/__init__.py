"""The esb-stack system in one process (`esb up --in-process`) and parameter sweeps over it (`esb sweep`).

The one package allowed to import several services' cycle code: it composes them (esb_inprocess.system) with
the same payloads between them as over Zenoh (esb_inprocess.wire), so that its recording equals a lockstep run's.
"""

# First: esb_simulator's package picks the headless GL backend (MUJOCO_GL), which mujoco reads once, when it is
# first imported; the blocks import mujoco (esb_robots.mujoco_scene) before esb_simulator in import order.
import esb_simulator  # noqa: F401
