"""One frame of a replayed log: the arm at the recorded joint positions in its MuJoCo scene, rendered offscreen (EGL,
as the simulator's camera), with the position tasks' targets as spheres, an overlay (simulation time, the stack, a
transition's progress, each task's h as a bar, holds and refused commands, a time line) and the recorded camera
image with vision's detection as an inset.

Views: "front" (over the arm's right shoulder towards the tag), "side" (from the arm's right), "top", "camera" (the
wrist camera itself) and "orbit" (the front view turning once about the scene over the video).
"""

from __future__ import annotations

from dataclasses import dataclass

from esb_robots.gl import gl_backend_in_use, select_gl_backend

select_gl_backend()  # before mujoco is imported: the GL backend is fixed then

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage  # noqa: E402
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage  # noqa: E402

from esb_robots import obstacle_geoms  # noqa: E402
from esb_robots.camera import CAMERA_NAME  # noqa: E402
from esb_robots.mujoco_scene import scene_spec  # noqa: E402
from esb_runtime.commands import CliError  # noqa: E402
from esb_runtime.images import ImageError, pixels  # noqa: E402
from esb_runtime.scene_entities import TARGET_COLORS, TARGET_RADIUS_M  # noqa: E402
from esb_tools.logs.replay import Replay, Status  # noqa: E402
from esb_tools.logs.video import VIEWS  # noqa: E402

LOOKAT = (0.45, 0.0, 0.45)  # [m] between the arm's base and the tag (1 m in front of it, 0.5 m up)
DISTANCE_M = 2.3
# (azimuth, elevation) [deg] of MuJoCo's free camera. Front: from behind the arm's right shoulder, facing the tag
# as the arm does (the tag's face is towards the arm); side: from the arm's right; the orbit starts at the front.
ANGLES = {"front": (35.0, -20.0), "side": (90.0, -10.0), "top": (90.0, -89.0), "orbit": (35.0, -20.0)}
INSET_FRACTION = 0.3  # the camera inset's width, of the frame's
REFUSED_SHOWN_S = 2.0  # [s] of simulation time a refused command stays on the overlay
WHITE, RED, GREEN, ORANGE, GREY, MAGENTA = (
    (255, 255, 255),
    (230, 40, 40),
    (60, 200, 80),
    (250, 160, 30),
    (90, 90, 90),
    (230, 60, 230),
)
FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class FrameRequest:
    """What to draw: the simulation time t [s], and how far through the video it is (0..1, for the orbit)."""

    t: float
    fraction: float = 0.0


class ReplayRenderer:
    """Renders frames of one replay at one size; close() frees the GL context (a context manager)."""

    def __init__(self, replay: Replay, width: int, height: int, view: str) -> None:
        if view not in VIEWS:
            raise CliError(f"--view {view!r}: use one of {', '.join(VIEWS)}")
        if gl_backend_in_use() not in ("egl", "osmesa"):
            raise CliError(f"mujoco renders with {gl_backend_in_use()!r}; offscreen rendering needs MUJOCO_GL=egl")
        spec = scene_spec(replay.arm)
        spec.visual.global_.offwidth, spec.visual.global_.offheight = max(width, 640), max(height, 480)
        spec.visual.quality.offsamples = 4  # a video is watched: smooth edges (the simulator's camera has none)
        try:
            self.model = spec.compile()
        except ValueError as exc:
            raise CliError(f"{replay.arm.description}: MuJoCo cannot build the scene: {exc}") from None
        missing = [n for n in replay.joint_names if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n) < 0]
        if missing:
            raise CliError(
                f"the log's joints {', '.join(missing)} are not joints of {replay.arm.name}'s scene: a log of "
                "another arm?"
            )
        self.replay, self.view, self.width, self.height = replay, view, width, height
        self.data = mujoco.MjData(self.model)
        self._adr = [int(self.model.joint(n).qposadr[0]) for n in replay.joint_names]
        self._renderer = mujoco.Renderer(self.model, height=height, width=width)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.lookat[:] = LOOKAT
        self._camera.distance = DISTANCE_M
        self._h_scale = _h_scales(replay)

    def __enter__(self) -> ReplayRenderer:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def close(self) -> None:
        self._renderer.close()

    def frame(self, request: FrameRequest) -> np.ndarray:
        """H x W x 3 uint8 RGB."""
        image = self._scene(request)
        self._overlay(image, request.t)
        self._inset(image, request.t)
        return image

    # --- the 3D scene ---------------------------------------------------------------------------------------
    def _scene(self, request: FrameRequest) -> np.ndarray:
        q = self.replay.states.at(request.t)
        if q is None:
            q = self.replay.states.values[0]
        self.data.qpos[self._adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        if self.view == "camera":
            self._renderer.update_scene(self.data, camera=CAMERA_NAME)
        else:
            azimuth, elevation = ANGLES[self.view]
            self._camera.azimuth = azimuth + (360.0 * request.fraction if self.view == "orbit" else 0.0)
            self._camera.elevation = elevation
            self._renderer.update_scene(self.data, camera=self._camera)
        scene = self._renderer.scene
        held = self.replay.targets_at(request.t)
        obstacle_geoms.draw(scene, obstacle_geoms.pack(held.obstacles, request.t))  # as the camera showed them
        for i, target in enumerate(held.targets):
            if scene.ngeom >= scene.maxgeom:
                break
            rgba = np.array([*TARGET_COLORS[i % len(TARGET_COLORS)], 0.85], np.float32)
            size = np.array([TARGET_RADIUS_M, 0.0, 0.0])
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, size, target.at(request.t),
                                np.eye(3).ravel(), rgba)  # fmt: skip
            scene.ngeom += 1
        return np.ascontiguousarray(self._renderer.render())

    # --- the overlay ----------------------------------------------------------------------------------------
    def _overlay(self, image: np.ndarray, t: float) -> None:
        scale = max(self.height / 720.0, 0.4)
        line = int(26 * scale)
        y = line
        status: Status | None = self.replay.statuses.at(t)
        _text(image, f"t = {t:7.3f} s   {self.replay.arm.name}", (10, y), scale, WHITE)
        y += line
        if status is not None:
            _text(image, f"stack: {status.stack}", (10, y), scale, WHITE)
            y += line
            if status.previous_stack and status.progress < 0.995:  # "100 %" would say it is over
                _text(
                    image,
                    f"transition from {status.previous_stack}: {100 * status.progress:3.0f} %",
                    (10, y),
                    scale,
                    ORANGE,
                )
                _bar(image, (10, y + 6), int(200 * scale), int(6 * scale), status.progress, ORANGE)
                y += line
            for name, h in status.h.items():
                y += 4
                fill = min(1.0, -h / self._h_scale.get(name, 1.0)) if h < 0 else 0.0
                colour = GREEN if name in status.stacked and h > -1e-3 else (ORANGE if name in status.stacked else GREY)
                _text(image, f"{name:>4}", (10, y), scale * 0.8, colour)
                _bar(image, (int(70 * scale), y - int(12 * scale)), int(200 * scale), int(12 * scale), fill, colour)
                _text(image, f"h {h: .2e}", (int(280 * scale), y), scale * 0.7, colour)
                y += line
        hold = self.replay.holds.at(t)
        if hold:
            _text(image, f"HOLD: {hold}", (10, y + line), scale, RED)
            y += line
        for stamp, what in self.replay.refused:
            if stamp <= t < stamp + REFUSED_SHOWN_S:
                _text(image, f"refused: {what}"[:90], (10, y + line), scale * 0.8, MAGENTA)
                y += line
        self._time_line(image, t)

    def _time_line(self, image: np.ndarray, t: float) -> None:
        """A strip along the bottom: where t is in the log, with the holds (red) and refusals (magenta) marked."""
        start, end = self.replay.start, self.replay.end
        span = max(end - start, 1e-9)
        x0, x1, y = 10, self.width - 10, self.height - 8
        cv2.line(image, (x0, y), (x1, y), GREY, 3)

        def x(s: float) -> int:
            return int(x0 + (x1 - x0) * min(max((s - start) / span, 0.0), 1.0))

        for stamp in self.replay.hold_marks:
            cv2.line(image, (x(stamp), y - 6), (x(stamp), y + 4), RED, 2)
        for stamp, _ in self.replay.refused:
            cv2.line(image, (x(stamp), y - 6), (x(stamp), y + 4), MAGENTA, 2)
        cv2.line(image, (x0, y), (x(t), y), WHITE, 3)

    # --- the camera inset -----------------------------------------------------------------------------------
    def _inset(self, image: np.ndarray, t: float) -> None:
        if self.view == "camera":
            return  # the view is the camera's already
        frame = self.replay.images.at(t)
        if frame is None:
            return
        camera = _decode(*frame)
        if camera is None:
            return
        detection = self.replay.detections.at(t)
        intrinsics = self.replay.intrinsics
        found = detection is not None and detection.position is not None and detection.position[2] > 0
        if found and intrinsics is not None:
            fx, fy, cx, cy, w, h = intrinsics
            sx, sy = camera.shape[1] / (w or camera.shape[1]), camera.shape[0] / (h or camera.shape[0])
            x, y, z = detection.position
            u, v = int((fx * x / z + cx) * sx), int((fy * y / z + cy) * sy)
            cv2.circle(camera, (u, v), max(camera.shape[0] // 12, 6), GREEN, 2)
            cv2.drawMarker(camera, (u, v), GREEN, cv2.MARKER_CROSS, max(camera.shape[0] // 20, 4), 2)
        width = int(self.width * INSET_FRACTION)
        height = max(int(camera.shape[0] * width / camera.shape[1]), 1)
        small = cv2.resize(camera, (width, height), interpolation=cv2.INTER_AREA)
        x0, y0 = self.width - width - 10, self.height - height - 20
        if x0 < 0 or y0 < 0:
            return
        image[y0 : y0 + height, x0 : x0 + width] = small
        cv2.rectangle(image, (x0 - 1, y0 - 1), (x0 + width, y0 + height), WHITE, 1)
        if detection is not None and not found:
            _text(image, "tag not detected", (x0 + 6, y0 + height - 8), max(self.height / 720.0, 0.4) * 0.8, RED)


def _decode(schema: str, payload: bytes) -> np.ndarray | None:
    """A recorded camera frame as RGB, None when it does not decode."""
    try:
        if schema == "foxglove.CompressedImage":
            data = np.frombuffer(CompressedImage.FromString(payload).data, np.uint8)
            bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        else:
            bgr = pixels(RawImage.FromString(payload))
            bgr = cv2.cvtColor(bgr, cv2.COLOR_GRAY2BGR) if bgr.ndim == 2 else bgr
    except (ImageError, ValueError):
        return None
    return None if bgr is None else np.ascontiguousarray(bgr[..., ::-1])


def _h_scales(replay: Replay) -> dict[str, float]:
    """Per task, the largest -h of the log: a bar is full there."""
    scales: dict[str, float] = {}
    for status in replay.statuses.values:
        for name, h in status.h.items():
            if h < 0:
                scales[name] = max(scales.get(name, 0.0), -h)
    return scales


def label(image: np.ndarray, text: str) -> None:
    """`text` at the bottom left of a frame, above the time line (which run a half of `esb log compare`'s video
    shows; the overlay is at the top left, the camera inset at the bottom right)."""
    scale = max(image.shape[0] / 720.0, 0.4)
    _text(image, text, (10, image.shape[0] - 22), scale, WHITE)


def _text(image: np.ndarray, text: str, at: tuple[int, int], scale: float, colour: tuple[int, int, int]) -> None:
    thickness = max(round(2 * scale), 1)
    cv2.putText(image, text, at, FONT, 0.7 * scale, (0, 0, 0), thickness + 2, cv2.LINE_AA)
    cv2.putText(image, text, at, FONT, 0.7 * scale, colour, thickness, cv2.LINE_AA)


def _bar(
    image: np.ndarray, at: tuple[int, int], width: int, height: int, fill: float, colour: tuple[int, int, int]
) -> None:
    x, y = at
    cv2.rectangle(image, (x, y), (x + width, y + height), GREY, 1)
    cv2.rectangle(image, (x, y), (x + int(width * min(max(fill, 0.0), 1.0)), y + height), colour, -1)
