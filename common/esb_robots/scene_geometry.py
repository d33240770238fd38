"""The visible geometry of an arm's MuJoCo scene (esb_robots.mujoco_scene) as plain data, each shape in the frame
the simulator's tf carries it in: a body of the arm (the simulator's frame_transforms names them after the bodies)
or "world" for everything else (the floor, the tag's board, obstacles).

A shape is one MuJoCo geom: a box, sphere, ellipsoid, cylinder, capsule, plane or triangle mesh, with its pose in
that frame, its size in metres (MuJoCo's convention: half-extents, radii, half-lengths) and its colour. The tag's
face is given apart (TagFace): its texture as cells of colour, for viewers that show no MuJoCo textures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from esb_robots.scene import TAG_SITE

if TYPE_CHECKING:
    import mujoco

WORLD_FRAME = "world"
TAG_CELLS = 10  # a tag36h11 face across: 6 data cells, a black and a white border each side (the 0.15 m face)
VISIBLE_GROUPS = (0, 1, 2)  # the geom groups MuJoCo's viewer and renderer show by default
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)  # MuJoCo's geom rgba when none is given: a material's colour wins then


@dataclass(frozen=True)
class Shape:
    """One geom: `kind` is MuJoCo's type name ("box", "sphere", "ellipsoid", "cylinder", "capsule", "plane",
    "mesh"); `pos` [m] and `quat` (w, x, y, z) its pose in `frame`; `size` MuJoCo's geom size [m]; `rgba` 0..1;
    `vertices` (n x 3, [m], in the geom's frame) and `faces` (m x 3 vertex indices) for a mesh."""

    name: str
    frame: str
    kind: str
    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray
    rgba: tuple[float, float, float, float]
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


@dataclass(frozen=True)
class TagFace:
    """The tag's printed face in the "tag" frame (z out of the face, x right, y up seen from the front): a square
    of `side` [m] centred on the frame's origin, `cells` (rows x cols x 3, RGB 0..1, top row first) of its
    texture."""

    side: float
    cells: np.ndarray


def arm_bodies(model: mujoco.MjModel) -> list[str]:
    """The bodies of the arm (its base and everything it carries), in the model's order: the frames the
    simulator's tf carries."""
    root = int(model.body_rootid[model.jnt_bodyid[0]])
    return [model.body(i).name for i in range(1, model.nbody) if model.body_rootid[i] == root]


def scene_shapes(model: mujoco.MjModel) -> list[Shape]:
    """Every visible geom of the scene, in the frame it moves with; static bodies' geoms at their pose in the
    world at the model's reference configuration."""
    import mujoco  # the [sim] extra's: the core imports esb_robots without it

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    arm = set(arm_bodies(model))
    shapes = []
    for g in range(model.ngeom):
        if int(model.geom_group[g]) not in VISIBLE_GROUPS:
            continue
        rgba = _rgba(model, g)
        if rgba[3] <= 0.0:
            continue
        body = model.body(int(model.geom_bodyid[g])).name
        if body in arm:
            frame, pos, quat = body, np.array(model.geom_pos[g]), np.array(model.geom_quat[g])
        else:
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, data.geom_xmat[g])
            frame, pos = WORLD_FRAME, np.array(data.geom_xpos[g])
        kind = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
        vertices = faces = None
        if kind == "mesh":
            vertices, faces = _mesh(model, int(model.geom_dataid[g]))
        name = model.geom(g).name or f"geom{g}"
        shapes.append(Shape(name, frame, kind, pos, quat, np.array(model.geom_size[g]), rgba, vertices, faces))
    return shapes


def tag_face(model: mujoco.MjModel, tag_geom: str = TAG_SITE, cells: int = TAG_CELLS) -> TagFace | None:
    """The face of the geom `tag_geom` (a box, textured with the tag) as `cells` x `cells` cells, each the
    colour of the texel at its centre; None when the scene has no such textured geom."""
    try:
        g = model.geom(tag_geom).id
    except KeyError:
        return None
    mat = int(model.geom_matid[g])
    if mat < 0:
        return None
    texels = _texture(model, mat)
    if texels is None:
        return None
    # the geom is turned by pi about z (mujoco_scene), so the texture as stored reads upright from the front
    h, w = texels.shape[:2]
    rows = ((np.arange(cells) + 0.5) * h / cells).astype(int)
    cols = ((np.arange(cells) + 0.5) * w / cells).astype(int)
    return TagFace(2.0 * float(model.geom_size[g][1]), texels[np.ix_(rows, cols)])


def _texture(model: mujoco.MjModel, mat: int) -> np.ndarray | None:
    """The RGB texture of material `mat` (rows x cols x 3, 0..1, top row first), None without one."""
    import mujoco

    tex = int(model.mat_texid[mat][int(mujoco.mjtTextureRole.mjTEXROLE_RGB)])
    if tex < 0:
        return None
    h, w, n = int(model.tex_height[tex]), int(model.tex_width[tex]), int(model.tex_nchannel[tex])
    adr = int(model.tex_adr[tex])
    return np.asarray(model.tex_data[adr : adr + h * w * n], dtype=np.float64).reshape(h, w, n)[..., :3] / 255.0


def _rgba(model: mujoco.MjModel, g: int) -> tuple[float, float, float, float]:
    """A geom's colour: its own, or its material's times the mean of the material's texture (a checker floor
    is its mean grey)."""
    rgba = np.array(model.geom_rgba[g], float)
    mat = int(model.geom_matid[g])
    if mat >= 0 and np.allclose(rgba, _DEFAULT_RGBA):
        rgba = np.array(model.mat_rgba[mat], float)
        texels = _texture(model, mat)
        if texels is not None:
            rgba[:3] *= texels.reshape(-1, 3).mean(axis=0)
    r, g_, b, a = (float(v) for v in rgba)
    return r, g_, b, a


def _mesh(model: mujoco.MjModel, mesh: int) -> tuple[np.ndarray, np.ndarray]:
    """A mesh's vertices [m] and triangles, in the frame of the geoms that use it (MuJoCo has re-centred it)."""
    v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
    f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
    return np.array(model.mesh_vert[v0 : v0 + nv], float), np.array(model.mesh_face[f0 : f0 + nf], np.int64)
