"""Reading a robot description (URDF or MJCF): the chain of joints from the base to a frame, the joints'
limits as the file gives them, and the checks that make it an arm this stack can drive.

pinocchio reads both formats the same way the controller will; errors say what is wrong with the file.
"""

from __future__ import annotations

import contextlib
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin


class DescriptionError(ValueError):
    """A description this stack cannot use, with what is wrong and what to do."""


@dataclass(frozen=True, eq=False)
class Chain:
    """The joints from the base to `frame`, with the limits the description gives them (inf where none)."""

    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limits: np.ndarray
    torque_limits: np.ndarray
    armature: np.ndarray
    locked_joints: tuple[str, ...]  # every other joint of the description


def example_robot_data_dir() -> Path:
    """The folder holding example-robot-data's `robots/`: share/example-robot-data under the cmeel prefix of
    the site-packages folder it was installed into (the package has no Python module to ask)."""
    for entry in sys.path:
        path = Path(entry or ".") / "cmeel.prefix" / "share" / "example-robot-data"
        if (path / "robots").is_dir():
            return path
    raise DescriptionError(
        "example-robot-data is not installed (no cmeel.prefix/share/example-robot-data/robots in any site-packages "
        "folder): pip install example-robot-data"
    )


def package_roots(description: Path) -> list[Path]:
    """Folders a `package://NAME/...` path of `description` may live in: example-robot-data's share folder's
    parent (for package://example-robot-data/...) and every folder above the description."""
    roots = list(description.resolve().parents)
    with contextlib.suppress(DescriptionError):
        roots.insert(0, example_robot_data_dir().parent)
    return roots


def resolve_package_path(uri: str, description: Path) -> Path:
    """The file a `package://NAME/rest` URI names: NAME as a folder next to or above the description."""
    rest = uri.removeprefix("package://")
    for root in package_roots(description):
        candidate = root / rest
        if candidate.exists():
            return candidate
        name, _, tail = rest.partition("/")
        if root.name == name and (root / tail).exists():
            return root / tail
    raise DescriptionError(f"{description}: cannot find {uri} (looked in the folders above the file)")


def urdf_text_with_paths(description: Path) -> str:
    """The URDF's text with every package:// and relative mesh path made absolute."""
    text = description.read_text()

    def absolute(match: re.Match[str]) -> str:
        name = match.group(2)
        if name.startswith("package://"):
            path = resolve_package_path(name, description)
        elif name.startswith("file://"):
            path = Path(name.removeprefix("file://"))
        else:
            path = (description.parent / name).resolve()
        return f"{match.group(1)}{path}{match.group(3)}"

    return re.sub(r'(filename\s*=\s*")([^"]+)(")', absolute, text)


def load_pinocchio(description: Path) -> pin.Model:
    """The description's full model, every joint movable (fixed base)."""
    if not description.is_file():
        raise DescriptionError(f"robot description {description} does not exist")
    try:
        if description.suffix.lower() == ".urdf":
            return pin.buildModelFromUrdf(str(description))
        return pin.buildModelFromMJCF(str(description))
    except Exception as exc:  # pinocchio raises plain RuntimeError / ValueError with the parser's message
        raise DescriptionError(f"{description}: not a readable URDF or MJCF: {exc}") from None


# The frames a task or --ee-frame may name: links / bodies first, then sites, as the MuJoCo scene looks them up
# (a URDF's fixed joints are no MuJoCo element, and a joint may share its name with a link)
_FRAME_KINDS = (pin.FrameType.BODY, pin.FrameType.OP_FRAME)


def frame_names(model: pin.Model) -> list[str]:
    """The frames a task or --ee-frame may name (bodies, links, sites), in the description's order."""
    return [f.name for f in model.frames if f.type in _FRAME_KINDS and f.name != "universe"]


def frame_id(model: pin.Model, frame: str) -> int | None:
    """pinocchio's id of the body, link or site `frame` (a body before a site of the same name); None if none."""
    for kind in _FRAME_KINDS:
        if model.existFrame(frame, kind):
            return int(model.getFrameId(frame, kind))
    return None


def require_frame(model: pin.Model, frame: str, description: Path, what: str) -> int:
    """pinocchio's id of `frame`; DescriptionError listing the frames there are when it has none."""
    fid = frame_id(model, frame)
    if fid is None:
        raise DescriptionError(
            f"{what} {frame!r} is not a frame of {description.name}; its frames: {', '.join(frame_names(model))}"
        )
    return fid


def require_fixed_base(model: pin.Model, description: Path) -> None:
    """DescriptionError for a joint that is not one revolute or prismatic degree of freedom, naming a floating
    base (a free-flyer or planar joint), and for a legged, humanoid or two-armed robot: two or more limbs of
    two or more joints each on the base, whichever frame would be the end effector."""
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1 or jm.nv != 1:
            kind = jm.shortname()
            if any(free in kind for free in ("FreeFlyer", "Planar", "Translation")) or jm.nv >= 6:
                raise DescriptionError(
                    f"{description.name}: joint {model.names[j]!r} ({kind}) gives the robot a floating base: a "
                    "legged or humanoid robot is not an arm; this stack controls fixed-base arms"
                )
            raise DescriptionError(
                f"{description.name}: joint {model.names[j]!r} is a {kind}: only revolute and prismatic joints "
                "with limits are supported (a continuous joint needs a <limit> with lower and upper)"
            )
    limbs = [
        [k for k in range(1, model.njoints) if _descends(model, k, j)]
        for j in range(1, model.njoints)
        if model.parents[j] == 0
    ]
    limbs = [limb for limb in limbs if len(limb) >= 2]
    if len(limbs) >= 2:
        listed = ", ".join(f"{model.names[limb[0]]} ({len(limb)} joints)" for limb in limbs)
        raise DescriptionError(
            f"{description.name}: {len(limbs)} limbs on its base, from joints {listed}: a legged or humanoid robot "
            "(floating base) or a two-armed one is not an arm; this stack controls one fixed-base arm"
        )


def chain_to(model: pin.Model, frame: str, description: Path) -> Chain:
    """The joints from the base to `frame` and their limits; DescriptionError for a floating base, a joint
    that is not one revolute or prismatic degree of freedom, or a second limb (a legged or humanoid robot)."""
    fid = require_frame(model, frame, description, "end-effector frame")
    require_fixed_base(model, description)
    joint = model.frames[fid].parentJoint
    chain: list[int] = []
    while joint > 0:
        chain.append(joint)
        joint = model.parents[joint]
    chain.reverse()
    if not chain:
        raise DescriptionError(f"{frame!r} is fixed to the base of {description.name}: no joint moves it")
    in_chain = set(chain)
    for j in range(1, model.njoints):
        if j in in_chain:
            continue
        # a joint off the chain that carries another joint below it starts a second limb (a leg, an arm)
        limb = [k for k in range(1, model.njoints) if k not in in_chain and _descends(model, k, j)]
        if len(limb) >= 2:
            raise DescriptionError(
                f"{description.name}: joints {', '.join(model.names[k] for k in limb)} form a second limb beside "
                f"the chain to {frame!r}: a legged or humanoid robot (floating base) is not an arm this stack "
                "controls"
            )
    idx = [model.joints[j].idx_q for j in chain]
    vdx = [model.joints[j].idx_v for j in chain]
    return Chain(
        joint_names=tuple(model.names[j] for j in chain),
        lower=np.array(model.lowerPositionLimit)[idx],
        upper=np.array(model.upperPositionLimit)[idx],
        velocity_limits=np.array(model.velocityLimit)[vdx],
        torque_limits=np.array(model.effortLimit)[vdx],
        armature=np.array(model.armature)[vdx],
        locked_joints=tuple(model.names[j] for j in range(1, model.njoints) if j not in in_chain),
    )


def _descends(model: pin.Model, joint: int, ancestor: int) -> bool:
    while joint > 0:
        if joint == ancestor:
            return True
        joint = model.parents[joint]
    return False
