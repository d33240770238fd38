"""Wrist camera: off-screen rendering of a simulation snapshot and the Foxglove messages around it.

A CameraRenderer owns its MjData (a copy of the snapshot's qpos), so it can render in another process
(esb_simulator.camera_process) while the physics keeps stepping; its GL context belongs to the
thread that created it.
"""

from __future__ import annotations

import mujoco
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from esb_robots import obstacle_geoms
from esb_robots.camera import CAMERA_NAME, CameraIntrinsics
from esb_robots.gl import gl_backend_in_use
from esb_robots.scene import CAMERA_SITE, EE_SITE, TAG_SITE
from esb_robots.scene_geometry import arm_bodies
from esb_simulator.physics import Snapshot

WORLD_FRAME = "world"
FRAME_SITES = (EE_SITE, CAMERA_SITE, TAG_SITE)


class CameraRenderer:
    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        backend = gl_backend_in_use()
        if backend not in ("egl", "osmesa"):
            raise RuntimeError(
                f"mujoco was imported with MUJOCO_GL={backend!r}; headless rendering needs egl "
                "(or osmesa): set MUJOCO_GL=egl or import esb_simulator before mujoco"
            )
        self.model = model
        self.data = mujoco.MjData(model)
        self.intrinsics = CameraIntrinsics.from_fovy(width, height)
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        # CPU rendering: shadows and reflections multiply the render time (notes-middleware §4.1)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._obstacles: np.ndarray | None = None  # the loaded snapshot's

    def load(self, snapshot: Snapshot) -> None:
        self._obstacles = snapshot.obstacles
        self.data.qpos[:] = snapshot.qpos
        self.data.time = snapshot.stamp
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def render(self) -> np.ndarray:
        """H x W x 3 uint8 RGB of the loaded snapshot, top row first."""
        self._renderer.update_scene(self.data, camera=CAMERA_NAME)
        obstacle_geoms.draw(self._renderer.scene, self._obstacles)  # visual only: no part of the model
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()


def _stamp(msg, stamp: float) -> None:
    msg.timestamp.FromNanoseconds(round(stamp * 1e9))


def raw_image(rgb: np.ndarray, stamp: float) -> RawImage:
    msg = RawImage(
        frame_id=CAMERA_SITE,
        width=rgb.shape[1],
        height=rgb.shape[0],
        encoding="rgb8",
        step=rgb.shape[1] * 3,
        data=rgb.tobytes(),
    )
    _stamp(msg, stamp)
    return msg


def calibration(intrinsics: CameraIntrinsics, stamp: float) -> CameraCalibration:
    K = intrinsics.K
    P = np.hstack([K, np.zeros((3, 1))])
    msg = CameraCalibration(
        frame_id=CAMERA_SITE,
        width=intrinsics.width,
        height=intrinsics.height,
        distortion_model="plumb_bob",
        D=[0.0] * 5,
        K=K.ravel().tolist(),
        R=np.eye(3).ravel().tolist(),
        P=P.ravel().tolist(),
    )
    _stamp(msg, stamp)
    return msg


def frame_transforms(model: mujoco.MjModel, data: mujoco.MjData, stamp: float) -> FrameTransforms:
    """world -> each body of the arm and the ee, camera and tag sites, from data's kinematics."""
    msg = FrameTransforms()
    quat = np.zeros(4)
    poses = [(name, data.xpos[model.body(name).id], data.xquat[model.body(name).id]) for name in arm_bodies(model)]
    for name in FRAME_SITES:
        site = model.site(name).id
        mujoco.mju_mat2Quat(quat, data.site_xmat[site])
        poses.append((name, data.site_xpos[site], quat.copy()))
    for name, pos, (w, x, y, z) in poses:
        tf = FrameTransform(parent_frame_id=WORLD_FRAME, child_frame_id=name)
        _stamp(tf, stamp)
        tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in pos)
        tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = float(x), float(y), float(z), float(w)
        msg.transforms.append(tf)
    return msg
