"""The tag's true pose in the camera frame, from the simulation: what vision would report, without a camera.

`esb up --no-camera` runs no camera and no vision; the simulator then publishes, at the camera rate, an
esb.TagDetection with ``source = "simulator"`` on simulator/tag (topics.TRUE_TAG), computed from the
scene's camera and tag sites at the state of that cycle. The look-at task follows it exactly as it follows
vision's detections (same message, same frames: position of the tag centre in the camera optical frame,
x right, y down, z forward [m]; the tag frame of the TAG_SITE, z out of the face). The tag counts as visible
when its centre projects inside the image in front of the camera.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from esb_robots.camera import CameraIntrinsics
from esb_robots.scene import CAMERA_SITE, TAG_ID, TAG_SITE
from esb_runtime.msgs import esb_pb2 as pb
from esb_simulator.physics import Snapshot

SOURCE = "simulator"


class TrueTag:
    """True tag detections of snapshots; owns its MjData (the physics' kinematics stay untouched)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.intrinsics = CameraIntrinsics.from_fovy(width, height)
        self._camera = model.site(CAMERA_SITE).id
        self._tag = model.site(TAG_SITE).id
        self._quat = np.zeros(4)
        self.frames = 0

    def detection(self, snapshot: Snapshot) -> pb.TagDetection:
        """The tag as the camera of `snapshot` would see it (header.stamp = the snapshot's stamp)."""
        d = self.data
        d.qpos[:] = snapshot.qpos
        mujoco.mj_kinematics(self.model, d)
        r_cam = d.site_xmat[self._camera].reshape(3, 3)
        p = r_cam.T @ (d.site_xpos[self._tag] - d.site_xpos[self._camera])
        self.frames += 1
        msg = pb.TagDetection(tag_id=TAG_ID, image_seq=self.frames, source=SOURCE, visible=self._in_view(p))
        msg.header.seq = self.frames
        msg.header.stamp = snapshot.stamp
        msg.header.wall_ns = time.time_ns()
        if msg.visible:
            mujoco.mju_mat2Quat(self._quat, (r_cam.T @ d.site_xmat[self._tag].reshape(3, 3)).ravel())
            w, x, y, z = self._quat
            msg.position.extend(p.tolist())
            msg.bearing.extend((p / np.linalg.norm(p)).tolist())
            msg.orientation.extend([float(x), float(y), float(z), float(w)])
        return msg

    def _in_view(self, p: np.ndarray) -> bool:
        if p[2] <= 1e-6:
            return False
        k = self.intrinsics
        u, v = k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy
        return bool(-0.5 <= u <= k.width - 0.5 and -0.5 <= v <= k.height - 0.5)
