"""The arm's scene as Foxglove SceneEntity messages (foxglove.SceneUpdate), each locked to a frame of the simulator's
tf (esb_simulator.camera.frame_transforms): the links' geometry, the static world (floor, the tag's board,
obstacles), the tag's face with its pattern, the wrist camera's frustum and the position tasks' targets.

MuJoCo's shapes map onto Foxglove's primitives (a capsule is a cylinder and two spheres, a plane a thin cube);
meshes are triangle lists, their vertices merged on a grid of MESH_CELL_M (vertex clustering), which thins the
finest meshes (the xArm 7's by a third) for republishing every few seconds and leaves coarse ones as they are.
Nothing needs a mesh file beside the log.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3

from esb_robots.scene import CAMERA_SITE, TAG_SITE
from esb_robots.scene_geometry import WORLD_FRAME, Shape, TagFace
from esb_robots.scene_targets import ObstacleTarget, PositionTarget

MESH_CELL_M = 0.002  # [m] grid the mesh vertices are merged on: finer detail is lost, which a 3D view hardly shows
PLANE_SIDE_M = 10.0  # [m] side of an infinite MuJoCo plane (size 0)
FRUSTUM_DEPTH_M = 0.3  # [m] how far the camera's frustum is drawn
TARGET_RADIUS_M = 0.025  # [m] the sphere at a position task's target
TARGET_COLORS = ((0.1, 0.6, 1.0), (1.0, 0.3, 0.6), (0.3, 0.85, 0.3), (0.95, 0.75, 0.1))  # task 1, 2, ... (cycling)
CAMERA_COLOR = (1.0, 0.9, 0.2, 1.0)
OBSTACLE_COLOR = (0.85, 0.2, 0.15, 0.6)  # the distance tasks' obstacles, half transparent


def link_entity_id(frame: str) -> str:
    """The id of the entity holding the geometry that moves with `frame`."""
    return f"geometry/{frame}"


def target_entity_id(task: str) -> str:
    return f"target/{task}"


def geometry_entities(shapes: Iterable[Shape]) -> list[SceneEntity]:
    """One entity per frame, with the primitives of its shapes."""
    entities: dict[str, SceneEntity] = {}
    for shape in shapes:
        entity = entities.get(shape.frame)
        if entity is None:
            entity = SceneEntity(frame_id=shape.frame, id=link_entity_id(shape.frame), frame_locked=True)
            entities[shape.frame] = entity
        _add_shape(entity, shape)
    return list(entities.values())


def tag_entity(face: TagFace) -> SceneEntity:
    """The tag's pattern on its face, a hair in front of the tag's geom, in the "tag" frame."""
    rows, cols = face.cells.shape[:2]
    cell = face.side / cols
    entity = SceneEntity(frame_id=TAG_SITE, id="tag", frame_locked=True)
    tri = entity.triangles.add()
    tri.pose.orientation.w = 1.0
    for r in range(rows):
        for c in range(cols):
            x0, y0 = -face.side / 2 + c * cell, face.side / 2 - (r + 1) * cell
            corners = ((x0, y0), (x0 + cell, y0), (x0 + cell, y0 + cell), (x0, y0 + cell))
            colour = _color((*face.cells[r, c], 1.0))
            for i in (0, 1, 2, 0, 2, 3):  # counter-clockwise seen from the front (+z)
                tri.points.add(x=corners[i][0], y=corners[i][1], z=0.0005)
                tri.colors.append(colour)
    return entity


def frustum_entity(fovy_deg: float, aspect: float, depth: float = FRUSTUM_DEPTH_M) -> SceneEntity:
    """The wrist camera's field of view as lines from its optical centre, in the "camera" frame (z forward,
    x right, y down); `aspect` width / height."""
    half_h = depth * math.tan(math.radians(fovy_deg) / 2)
    half_w = half_h * aspect
    corners = [(-half_w, -half_h), (half_w, -half_h), (half_w, half_h), (-half_w, half_h)]
    entity = SceneEntity(frame_id=CAMERA_SITE, id="camera_frustum", frame_locked=True)
    lines = entity.lines.add(
        type=LinePrimitive.LINE_LIST, thickness=2.0, scale_invariant=True, color=_color(CAMERA_COLOR)
    )
    lines.pose.orientation.w = 1.0
    for i, (x, y) in enumerate(corners):
        nx, ny = corners[(i + 1) % 4]
        lines.points.extend(
            [Point3(), Point3(x=x, y=y, z=depth), Point3(x=x, y=y, z=depth), Point3(x=nx, y=ny, z=depth)]
        )
    return entity


def target_entity(target: PositionTarget, index: int, t: float) -> SceneEntity:
    """A sphere and the task's name at p_d(t), in the world frame; `index` picks its colour."""
    p = target.at(t)
    rgba = (*TARGET_COLORS[index % len(TARGET_COLORS)], 0.8)
    entity = SceneEntity(frame_id=WORLD_FRAME, id=target_entity_id(target.name), frame_locked=True)
    d = 2 * TARGET_RADIUS_M
    entity.spheres.add(pose=_pose(p, (1.0, 0.0, 0.0, 0.0)), size=_vec(d, d, d), color=_color(rgba))
    entity.texts.add(
        pose=_pose(p + np.array([0.0, 0.0, 1.6 * TARGET_RADIUS_M]), (1.0, 0.0, 0.0, 0.0)),
        billboard=True, font_size=14.0, scale_invariant=True, color=_color((*rgba[:3], 1.0)),
        text=f"{target.name} target",
    )  # fmt: skip
    return entity


def obstacle_entity_id(task: str) -> str:
    return f"obstacle/{task}"


def obstacle_entity(obstacle: ObstacleTarget, t: float) -> SceneEntity:
    """A distance task's obstacle at its position at t, in the world frame, with the task's name."""
    p = obstacle.at(t)
    entity = SceneEntity(frame_id=WORLD_FRAME, id=obstacle_entity_id(obstacle.name), frame_locked=True)
    size = np.pad(obstacle.size, (0, 3 - obstacle.size.size))
    shape = Shape(obstacle.name, WORLD_FRAME, obstacle.shape, p, _rpy_quat(obstacle.rpy), size, OBSTACLE_COLOR)
    _add_shape(entity, shape)
    entity.texts.add(
        pose=_pose(p + np.array([0.0, 0.0, float(np.max(size, initial=0.0)) + 0.03]), (1.0, 0.0, 0.0, 0.0)),
        billboard=True, font_size=14.0, scale_invariant=True, color=_color((*OBSTACLE_COLOR[:3], 1.0)),
        text=obstacle.name,
    )  # fmt: skip
    return entity


def _rpy_quat(rpy: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (0.5 * float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])  # fmt: skip


def stamp(entities: Iterable[SceneEntity], t: float) -> None:
    """Set every entity's timestamp to the simulation time t [s] (the tf's stamps)."""
    for entity in entities:
        entity.timestamp.FromNanoseconds(round(t * 1e9))


def simplify_mesh(vertices: np.ndarray, faces: np.ndarray, cell: float = MESH_CELL_M) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: vertices within one grid cell of `cell` [m] become one (their mean), triangles that
    collapse are dropped."""
    keys = np.floor(vertices / cell).astype(np.int64)
    _, index, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    merged = np.zeros((index.size, 3))
    np.add.at(merged, inverse, vertices)
    merged /= np.bincount(inverse, minlength=index.size)[:, None]
    tris = inverse[faces]
    keep = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    return merged, tris[keep]


def _add_shape(entity: SceneEntity, s: Shape) -> None:
    color, pose, (a, b, c) = _color(s.rgba), _pose(s.pos, s.quat), (float(v) for v in s.size)
    if s.kind == "box":
        entity.cubes.add(pose=pose, size=_vec(2 * a, 2 * b, 2 * c), color=color)
    elif s.kind == "sphere":
        entity.spheres.add(pose=pose, size=_vec(2 * a, 2 * a, 2 * a), color=color)
    elif s.kind == "ellipsoid":
        entity.spheres.add(pose=pose, size=_vec(2 * a, 2 * b, 2 * c), color=color)
    elif s.kind in ("cylinder", "capsule"):
        entity.cylinders.add(pose=pose, size=_vec(2 * a, 2 * a, 2 * b), color=color)
        if s.kind == "capsule":
            axis = _rotation(s.quat)[:, 2]
            for end in (-1.0, 1.0):
                entity.spheres.add(
                    pose=_pose(s.pos + end * b * axis, s.quat), size=_vec(2 * a, 2 * a, 2 * a), color=color
                )
    elif s.kind == "plane":
        sx, sy = (2 * a if a > 0 else PLANE_SIDE_M), (2 * b if b > 0 else PLANE_SIDE_M)
        below = s.pos - 0.0005 * _rotation(s.quat)[:, 2]  # its top face where the plane is
        entity.cubes.add(pose=_pose(below, s.quat), size=_vec(sx, sy, 0.001), color=color)
    elif s.kind == "mesh" and s.vertices is not None and s.faces is not None:
        vertices, faces = simplify_mesh(s.vertices, s.faces)
        tri = TriangleListPrimitive(pose=pose, color=color)
        tri.points.extend(Point3(x=x, y=y, z=z) for x, y, z in np.round(vertices, 5).tolist())
        tri.indices.extend(faces.reshape(-1).tolist())
        entity.triangles.append(tri)


def _rotation(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = (float(v) for v in np.asarray(quat, float) / np.linalg.norm(quat))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _pose(pos: Iterable[float], quat: Iterable[float]) -> Pose:
    """A Pose from a position [m] and a MuJoCo quaternion (w, x, y, z)."""
    (px, py, pz), (w, x, y, z) = (float(v) for v in pos), (float(v) for v in quat)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = px, py, pz
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = x, y, z, w
    return pose


def _vec(x: float, y: float, z: float) -> Vector3:
    return Vector3(x=x, y=y, z=z)


def _color(rgba: Iterable[float]) -> Color:
    r, g, b, a = (float(v) for v in rgba)
    return Color(r=r, g=g, b=b, a=a)
