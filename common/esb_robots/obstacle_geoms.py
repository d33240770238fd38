"""The world's obstacles in a rendered MuJoCo scene: decorative geoms added to an mjvScene after update_scene, so the
wrist camera (esb_simulator.camera) and `esb log video` (esb_tools.logs.render) show them.

Visual only: they are no part of the simulator's mjModel, so the arm never touches them in the physics (the scene has
no contacts at all, esb_robots.mujoco_scene; the controller's distance tasks keep the arm away). They change at run
time without recompiling the model.

A frame's obstacles travel as rows of floats (the camera renders in another process, from shared memory:
esb_simulator.snapshot_buffer), at most SLOTS of them, each [shape code (0: none), size x3, position x3, quaternion
w x y z]; pack() makes the rows at a sim time, draw() adds them to a scene. Needs the [sim] extra (mujoco), as
esb_robots.mujoco_scene does: the core alone never imports it.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np

from esb_robots.scene_targets import ObstacleTarget

SLOTS = 16  # obstacles a camera frame shows (the first ones, in the order they came)
ROW = 11  # floats per obstacle: code, size[3], pos[3], quat[4]
RGBA = (0.85, 0.2, 0.15, 0.6)  # half transparent red, as the 3D scene draws them (esb_runtime.scene_entities)
PLANE_HALF_M = 2.0  # [m] half side drawn of a plane (unbounded in the distance tasks)
_GEOMS = {
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "plane": mujoco.mjtGeom.mjGEOM_PLANE,
}
CODES = {shape: i + 1 for i, shape in enumerate(_GEOMS)}
_SHAPES = {code: shape for shape, code in CODES.items()}


def empty() -> np.ndarray:
    """SLOTS rows of no obstacle."""
    return np.zeros((SLOTS, ROW))


def pack(obstacles: Iterable[ObstacleTarget], t: float) -> np.ndarray:
    """The rows (SLOTS, ROW) of the first SLOTS obstacles at sim time t [s] (MuJoCo's sizes [m], world frame)."""
    rows = empty()
    for row, obstacle in zip(rows, obstacles, strict=False):
        size = np.zeros(3)
        if obstacle.shape == "plane":
            size[:] = (PLANE_HALF_M, PLANE_HALF_M, 0.1)
        else:
            size[: obstacle.size.size] = obstacle.size
        quat = np.zeros(4)
        mujoco.mju_euler2Quat(quat, np.asarray(obstacle.rpy, float), "XYZ")  # extrinsic x, y, z: URDF's rpy
        row[0] = CODES[obstacle.shape]
        row[1:4], row[4:7], row[7:11] = size, obstacle.at(t), quat
    return rows


def draw(scene: mujoco.MjvScene, rows: np.ndarray | None) -> int:
    """Add the rows' obstacles to `scene` (after update_scene, before render) as long as it has room; how many."""
    if rows is None:
        return 0
    added = 0
    mat = np.zeros(9)
    rgba = np.array(RGBA, np.float32)
    for row in rows:
        code = int(row[0])
        if code == 0 or scene.ngeom >= scene.maxgeom:
            continue
        mujoco.mju_quat2Mat(mat, row[7:11])
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], _GEOMS[_SHAPES[code]], row[1:4], row[4:7], mat, rgba)
        scene.ngeom += 1
        added += 1
    return added
