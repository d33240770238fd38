"""The arm's collision geometry (a pinocchio GeometryModel, distances by coal) and the distance between two convex
bodies with its gradient.

For two bodies 1 and 2 with witness points p1, p2 and the unit normal n from 1 to 2 (coal's), the signed distance
is d = n^T (p2 - p1) (negative in penetration) and, both points moving with their bodies,

    dd/dq = n^T (J_2(p2) - J_1(p1)),   J_k(p) = J_v,k - [p - o_k]_x J_omega,k

with J_v,k, J_omega,k the world-aligned Jacobian of the joint carrying body k at its origin o_k (zero for a body
fixed in the world). A body moving in the world at velocity v (an obstacle on a trajectory) adds dd/dt = n^T v_2.
This is the gradient of the paper's h = d - d_min (eq. 7's dh/dq, dh/dt) away from the points where the witness
pair jumps (a non-convex body, a switch of the closest pair), where h is continuous and its gradient is not.

Meshes are replaced by their convex hulls (qhull's, through coal: conservative, the hull contains the mesh; coal's
GJK on a hull is ~5x faster than on the mesh's bounding-volume tree here).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

import coal
import numpy as np
import pinocchio as pin

PRIMITIVES = ("sphere", "box", "capsule", "cylinder", "plane")
SHAPES = (*PRIMITIVES, "mesh")  # a mesh: its file's convex hull (mesh_geometry)
SHAPE_SIZES = {"sphere": 1, "box": 3, "capsule": 2, "cylinder": 2, "plane": 0, "mesh": 0}  # entries of `size`
MESH_SUFFIXES = (".stl", ".obj", ".dae", ".ply")  # what coal's loader (assimp) reads


def shape_geometry(shape: str, size: np.ndarray) -> coal.CollisionGeometry:
    """A coal body in its own frame, sizes as MuJoCo's [m]: sphere [radius], box [half x, half y, half z], capsule
    and cylinder [radius, half length] along z; plane: the half-space z <= 0 (its surface through the origin)."""
    if shape == "sphere":
        return coal.Sphere(float(size[0]))
    if shape == "box":
        return coal.Box(*(2.0 * np.asarray(size[:3], float)))
    if shape == "capsule":
        return coal.Capsule(float(size[0]), 2.0 * float(size[1]))
    if shape == "cylinder":
        return coal.Cylinder(float(size[0]), 2.0 * float(size[1]))
    if shape == "plane":
        return coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0)
    raise ValueError(f"unknown shape {shape!r}; known: {', '.join(SHAPES)}")


def mesh_geometry(path: str, scale: float = 1.0) -> coal.CollisionGeometry:
    """The convex hull (qhull's, as an arm's meshes get: _convex) of the mesh in the file at `path` (STL, OBJ, ...),
    its vertices scaled by `scale`; ValueError in one line for a missing or unreadable file or one with no volume."""
    from pathlib import Path

    file = Path(path)
    if file.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"{path!r} is not a mesh file ({', '.join(MESH_SUFFIXES)})")
    if not file.is_file():
        raise ValueError(f"no such file {path!r}")
    try:
        mesh = coal.MeshLoader().load(str(file), np.full(3, float(scale)))
        if mesh.num_vertices < 4:
            raise ValueError("fewer than 4 vertices")
        return _convex(mesh)
    except (ValueError, RuntimeError) as exc:
        reason = " ".join(str(exc).split())
        reason = reason.split("message: ", 1)[-1].split(" Hint:")[0][:160]  # coal's message, not its source location
        raise ValueError(f"cannot read the mesh {path!r}: {reason}") from None


@dataclass
class Closest:
    """One pair's signed distance d [m], its witness points p1, p2 [m, world] and normal n (from 1 to 2)."""

    d: float
    p1: np.ndarray
    p2: np.ndarray
    n: np.ndarray


class CollisionGeometry:
    """The collision bodies of an arm, attached to its pinocchio model (same joints): each body's name, the link
    (frame) it belongs to, its convex coal geometry, its placement at the model's current q. `exclude`: pairs of
    link names whose bodies never count as a self-collision pair; `home`: the arm's start [rad] (self_pairs)."""

    SAMPLES = 64  # random postures (fixed seed) self_pairs tries for pairs that are always touching
    TOUCHING = 0.5  # the share of them a pair may touch in before it is taken for one that always touches

    def __init__(
        self,
        model: pin.Model,
        geometry: pin.GeometryModel,
        exclude: Sequence[tuple[str, str]] = (),
        home: np.ndarray | None = None,
    ):
        self.model = model
        self.geometry = geometry
        self.names = tuple(o.name for o in geometry.geometryObjects)
        self.links = tuple(model.frames[o.parentFrame].name for o in geometry.geometryObjects)
        self.joints = tuple(int(o.parentJoint) for o in geometry.geometryObjects)
        self.shapes = tuple(_convex(o.geometry) for o in geometry.geometryObjects)
        self.exclude = {frozenset(p) for p in exclude}
        self.home = pin.neutral(model) if home is None else np.asarray(home, float)
        self._self_pairs: list[tuple[int, int]] | None = None
        self._request = distance_request(coal.DistanceRequest())
        self._result = coal.DistanceResult()
        self._world_j = np.zeros((6, model.nv))  # data.J at the stamp (world_jacobian)
        self._supports = np.zeros((model.njoints, model.nv))  # 1 where a column's joint moves the row's joint
        for joint in range(1, model.njoints):
            for moving in model.supports[joint][1:]:
                j = model.joints[moving]
                self._supports[joint, j.idx_v : j.idx_v + j.nv] = 1.0
        self._frames_stamp = -1

    def __len__(self) -> int:
        return len(self.names)

    def indices(self, links: Sequence[str] | None = None) -> list[int]:
        """The bodies on the given links (all: None); ValueError naming the links there are for an unknown one."""
        if links is None:
            return list(range(len(self.names)))
        unknown = [link for link in links if link not in self.links]
        if unknown:
            known = ", ".join(dict.fromkeys(self.links))
            raise ValueError(f"no collision body on {', '.join(unknown)}; the links with one: {known}")
        return [i for i, link in enumerate(self.links) if link in links]

    def self_pairs(self) -> list[tuple[int, int]]:
        """The arm's default self-collision pairs: bodies on different, non-adjacent links (the joint of one is
        not the parent of the other's), not excluded, and not touching at home nor in more than TOUCHING of
        SAMPLES random postures within the joint limits (the same list every time: the seed is fixed)."""
        if self._self_pairs is None:
            parents = self.model.parents
            candidates = [
                (i, j)
                for i, j in combinations(range(len(self.names)), 2)
                if self.joints[i] != self.joints[j]
                and parents[self.joints[i]] != self.joints[j]
                and parents[self.joints[j]] != self.joints[i]
                and frozenset((self.links[i], self.links[j])) not in self.exclude
            ]
            rng = np.random.default_rng(0)
            lo = np.clip(self.model.lowerPositionLimit, -np.pi, np.pi)
            hi = np.clip(self.model.upperPositionLimit, -np.pi, np.pi)
            postures = [self.home, *(rng.uniform(lo, hi) for _ in range(self.SAMPLES))]
            touching = np.zeros((len(postures), len(candidates)), bool)
            data, gdata = self.model.createData(), self.geometry.createData()
            for k, q in enumerate(postures):
                pin.forwardKinematics(self.model, data, q)
                pin.updateGeometryPlacements(self.model, data, self.geometry, gdata)
                for c, (i, j) in enumerate(candidates):
                    tf = [coal.Transform3s(gdata.oMg[b].rotation, gdata.oMg[b].translation) for b in (i, j)]
                    touching[k, c] = self.distance(self.shapes[i], tf[0], self.shapes[j], tf[1]).d <= 0.0
            keep = ~touching[0] & (touching[1:].mean(axis=0) <= self.TOUCHING)
            self._self_pairs = [pair for pair, ok in zip(candidates, keep, strict=True) if ok]
        return list(self._self_pairs)

    def world_jacobian(self, data: pin.Data, stamp: int) -> tuple[np.ndarray, np.ndarray]:
        """(J (6, nv), supports (njoints, nv)) at the model's q (data after computeJointJacobians), once per stamp:
        pinocchio's joint Jacobians in the WORLD frame (the linear part the velocity of the point at the world's
        origin), and for each joint the columns of the joints that move it (none for the universe, joint 0). The
        velocity of a point p fixed to joint k's body is then v = (J_v + [p]_x^T J_w) masked by supports[k]."""
        if stamp != self._frames_stamp:
            self._world_j = np.array(data.J)
            self._frames_stamp = stamp
        return self._world_j, self._supports

    def distance(
        self,
        shape1: coal.CollisionGeometry,
        tf1: coal.Transform3s,
        shape2: coal.CollisionGeometry,
        tf2: coal.Transform3s,
    ) -> Closest:
        """The signed distance between two placed bodies, with witness points and normal (module docstring)."""
        res = self._result
        res.clear()
        coal.distance(shape1, tf1, shape2, tf2, self._request, res)
        p1, p2 = np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
        n = np.array(res.normal)
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:  # touching exactly: any direction is a subgradient; take the points' own
            n = p2 - p1
            norm = float(np.linalg.norm(n)) or 1.0
        return Closest(float(res.min_distance), p1, p2, n / norm)


class PairDistances:
    """The distances of a fixed list of pairs of an arm's bodies (indices into a CollisionGeometry) in one C++ call:
    pinocchio's computeDistances over a GeometryModel of the bodies' convex shapes holding those pairs, with coal's
    request as CollisionGeometry.distance makes it (same distances, witness points and normals), and every pair's
    gradient dd/dq = n^T (J_j(p2) - J_i(p1)) (the module docstring) in a few array operations. The Python path
    costs 60-200 us per pair; this one a few us (bench/controller.py --only collision)."""

    WORLD = -1  # in a pair: the world body (`world`), placed by distances()

    def __init__(
        self,
        geometry: CollisionGeometry,
        pairs: Sequence[tuple[int, int]],
        world: coal.CollisionGeometry | None = None,
    ):
        """`world`: a body fixed in the world (an obstacle), index WORLD in `pairs`, its placement given to each
        distances() call (its gradient part is zero: joint 0)."""
        self.geometry = geometry
        self.world = world
        gm = pin.GeometryModel()
        for obj, shape in zip(geometry.geometry.geometryObjects, geometry.shapes, strict=True):
            copy = pin.GeometryObject(obj)
            copy.geometry = shape  # the convex hull a mesh is replaced by (_convex), as in CollisionGeometry
            gm.addGeometryObject(copy)
        self._world = len(geometry.shapes)  # the world body's index in gm
        if world is not None:
            gm.addGeometryObject(pin.GeometryObject("world_body", 0, 0, pin.SE3.Identity(), world))
        pairs = [(self._world if i == self.WORLD else i, self._world if j == self.WORLD else j) for i, j in pairs]
        for i, j in pairs:
            gm.addCollisionPair(pin.CollisionPair(int(i), int(j)))
        self._gm, self._gd = gm, gm.createData()
        for request in self._gd.distanceRequests:
            # pinocchio's call places the pair differently (relative to the first body): its GJK stops elsewhere
            # within the tolerance, so a tighter one keeps d as smooth in q as the Python path's (3e-11 m apart)
            distance_request(request).gjk_tolerance = 1e-11
        self.first = np.array([i for i, _ in pairs], int)
        self.second = np.array([j for _, j in pairs], int)
        joints = np.array([*geometry.joints, 0], int)  # the world body's joint: the universe
        self._joint1, self._joint2 = joints[self.first], joints[self.second]

    def distances(
        self, model: pin.Model, data: pin.Data, world: coal.Transform3s | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(d (P,) [m], p1 (P, 3), p2 (P, 3) [m, world], n (P, 3) unit, from 1 to 2) of every pair at data's q,
        the world body at `world`."""
        pin.updateGeometryPlacements(model, data, self._gm, self._gd)
        if world is not None:
            self._gd.oMg[self._world] = pin.SE3(world.getRotation(), world.getTranslation())
        pin.computeDistances(self._gm, self._gd)
        results = self._gd.distanceResults
        d = np.array([r.min_distance for r in results])
        p1 = np.array([r.getNearestPoint1() for r in results])
        p2 = np.array([r.getNearestPoint2() for r in results])
        n = np.array([r.normal for r in results])
        norm = np.linalg.norm(n, axis=1)
        touching = norm < 1e-12  # any direction is a subgradient: take the points' own (as distance())
        if touching.any():
            n[touching] = p2[touching] - p1[touching]
            norm[touching] = np.linalg.norm(n[touching], axis=1)
        n /= np.where(norm > 0.0, norm, 1.0)[:, None]
        return d, p1, p2, n

    def gradients(self, data: pin.Data, stamp: int, p1: np.ndarray, p2: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(P, nv): each pair's dd/dq = n^T J_2(p2) - n^T J_1(p1), with n^T J_k(p) = ([n, p x n] . J) masked by the
        columns that move body k (J in the WORLD frame: CollisionGeometry.world_jacobian)."""
        J, supports = self.geometry.world_jacobian(data, stamp)
        v1 = np.hstack((n, _cross(p1, n))) @ J
        v2 = np.hstack((n, _cross(p2, n))) @ J
        return v2 * supports[self._joint2] - v1 * supports[self._joint1]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (P, 3) arrays (np.cross's general path costs more than these six products)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def distance_request(request: coal.DistanceRequest) -> coal.DistanceRequest:
    """The request set as every distance here is computed: Nesterov-accelerated GJK, stopped when the duality gap
    (a bound on its distance's error) is below 1e-9 m: coal's default GJK stops early on a mesh's hull, ~1e-5 m too
    far, by a different amount in nearby postures."""
    request.gjk_variant = coal.GJKVariant.NesterovAcceleration
    request.gjk_convergence_criterion = coal.GJKConvergenceCriterion.DualityGap
    request.gjk_convergence_criterion_type = coal.GJKConvergenceCriterionType.Absolute
    request.gjk_tolerance = 1e-9
    request.gjk_max_iterations = 256
    return request


def _convex(shape: coal.CollisionGeometry) -> coal.CollisionGeometry:
    """A mesh's convex hull; any other shape as it is."""
    if isinstance(shape, coal.BVHModelBase):
        # qhull's hull (its faces and each vertex's neighbours): GJK's support search walks it; the mesh's bare vertex
        # set as a "convex" (buildConvexRepresentation) left GJK up to 5 mm short of converging on the UR5's wrist
        shape.buildConvexHull(True, "Qt")
        return shape.convex
    return shape


def rpy_rotation(rpy: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) of [roll, pitch, yaw] [rad] (as URDF's rpy)."""
    return np.asarray(pin.rpy.rpyToMatrix(*np.asarray(rpy, float)))
