"""franka-sim on one address with esb-stack's FR3: run by `esb franka-sim` with franka-sim's own interpreter.

    <franka-sim venv>/bin/python sim_server.py --host 127.0.0.1 [--urdf FR3.urdf] [--enforce-motion-limits]
                                               [--enforce-comm-constraints]

This file runs in franka-sim's environment (it pins numpy 1.26 and MuJoCo < 3.3, scripts/setup-franka-sim.sh),
not in esb-stack's: it imports only the standard library, mujoco and franka_sim.

franka-sim needs an MJCF of the FR3 ($FR3_MJCF; otherwise it downloads one). It is built here, at every start,
from the URDF esb-stack's controller uses (common/esb_robots/model/fr3.urdf), so that the two models agree: the
URDF through MuJoCo's importer, every joint given the 0.5 kg m^2 armature the controller's model adds
(esb_robots.fr3.ARMATURE) and every geom left out of contacts (the spheres are drawing aids).
franka-sim serves its own fr3.urdf to libfranka (GetRobotModel): the same links and inertials.

The server binds the FCI's fixed ports (TCP 1337, UDP state to the client) on --host only: a loopback address
(any of 127.0.0.0/8) keeps it off the network. SIGINT and SIGTERM stop it.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
from pathlib import Path

import mujoco

ARMATURE = 0.5  # [kg m^2] as esb_robots.fr3.ARMATURE (tests/test_franka_cli.py checks that they agree)
DEFAULT_URDF = Path(__file__).resolve().parents[3] / "common" / "esb_robots" / "model" / "fr3.urdf"


def fr3_mjcf(urdf: Path) -> str:
    """The MJCF text of the FR3 for franka-sim, from esb-stack's URDF (module docstring)."""
    spec = mujoco.MjSpec.from_string(urdf.read_text())
    for joint in spec.joints:
        joint.armature = ARMATURE
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 0, 0
    spec.compile()
    return spec.to_xml()


def _stop(*_: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="sim_server.py", description=__doc__.split("\n")[0])
    p.add_argument("--host", default="127.0.0.1", help="the address to serve on (default %(default)s)")
    p.add_argument("--urdf", type=Path, default=DEFAULT_URDF, help="the FR3 description (default: esb-stack's)")
    p.add_argument("--enforce-motion-limits", action="store_true", help="abort a motion on a limit violation")
    p.add_argument("--enforce-comm-constraints", action="store_true", help="abort after 20 lost commands")
    args = p.parse_args(argv)
    try:
        mjcf = fr3_mjcf(args.urdf)
    except (OSError, ValueError) as exc:
        print(f"esb franka-sim: cannot build the FR3 model from {args.urdf}: {exc}", file=sys.stderr)
        return 2
    folder = tempfile.mkdtemp(prefix="esb-franka-sim-")
    model = Path(folder) / "fr3.xml"
    model.write_text(mjcf)
    os.environ["FR3_MJCF"] = str(model)  # read by franka-sim when it builds its scene
    from franka_sim import FrankaSimServer

    signal.signal(signal.SIGTERM, _stop)
    server = FrankaSimServer(
        host=args.host,
        enable_gripper=False,
        enforce_motion_limits=args.enforce_motion_limits,
        enforce_comm_constraints=args.enforce_comm_constraints,
    )
    print(f"esb franka-sim: FR3 on {args.host} (FCI port 1337), model {model}", flush=True)
    try:
        server.start()
    except KeyboardInterrupt:
        pass
    except OSError as exc:
        print(f"esb franka-sim: cannot serve on {args.host}: {exc}", file=sys.stderr)
        return 1
    finally:
        server.stop()
        model.unlink(missing_ok=True)
        os.rmdir(folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
