"""Generate the Zenoh credentials and the router's access control for one docker compose deployment.

    python3 docker/gen_credentials.py [--dir docker/secrets] [--uid 1000 --gid 1000] [--force]

Writes, under --dir (git-ignored, never committed):
  router/zenoh.json5      the router's session config: user/password dictionary and access_control
  router/dictionary.txt   user:password, one line per service
  <service>/zenoh.json5   each service's session config with its own user and password
Each container mounts only its own folder. The rules (each key has one writer, only the supervisor
changes the stack, ...) are defined once, in services/supervisor/esb_supervisor/secure.py, which
`esb up --secure` uses too; this script is a thin wrapper that works without the esb packages installed.
Rotate: run again with --force, then `docker compose up -d --force-recreate` (the router reads the
dictionary at start, so every service must restart with its new password).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

try:
    from esb_supervisor import secure
except ImportError:  # a host without the esb packages: the module is standard library only
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "services" / "supervisor"))
    from esb_supervisor import secure

SERVICES = secure.SERVICES
access_control = secure.access_control


def generate(out: Path, uid: int | None = None, gid: int | None = None, system: Path | None = None) -> dict[str, str]:
    """The compose deployment's files under `out` (router on tcp/0.0.0.0:7447, folders mounted on
    /etc/esb/zenoh); returns the passwords by user. `system`: a system file of several robots and hosts
    (docker/fleet.yaml): a user per (service, robot), each robot's rules on its own keys, a router per host."""
    fleet = {} if system is None else fleet_of(system)
    return secure.generate(out, uid, gid, listen=secure.DOCKER_LISTEN, config_dir=secure.DOCKER_CONFIG_DIR, **fleet)


def fleet_of(path: Path) -> dict:
    """generate()'s robots, routers and hub for the system file at `path` (needs the esb packages: pydantic)."""
    try:
        from esb_config.load import SystemFileError, load
        from esb_config.resolve import resolve
    except ImportError:
        raise SystemExit(
            "gen_credentials.py: --system reads the system file with the esb packages: run `bash scripts/setup.sh` "
            "and use .venv/bin/python"
        ) from None
    try:
        system = resolve(load(str(path)))
    except SystemFileError as exc:
        raise SystemExit(f"gen_credentials.py: {exc}") from None
    routers = [secure.host_router(h.name) for h in system.hosts] if len(system.hosts) > 1 else []
    return {
        "robots": [str(r.name) for r in system.robots],
        "routers": routers,
        "hub": secure.host_router(system.hub()) if routers else None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dir", type=Path, default=Path(__file__).resolve().parent / "secrets")
    parser.add_argument(
        "--uid",
        type=int,
        default=int(os.environ.get("ESB_UID", "1000")),
        help="owner of the files when run as root (the containers' user, default $ESB_UID or 1000)",
    )
    parser.add_argument("--gid", type=int, default=int(os.environ.get("ESB_GID", "1000")))
    parser.add_argument("--force", action="store_true", help="replace existing credentials (rotation)")
    parser.add_argument(
        "--system",
        type=Path,
        help="the system file of a fleet (docker/fleet.yaml, docker-compose.fleet.yml): its robots and hosts",
    )
    args = parser.parse_args(argv)
    if (args.dir / "router" / "dictionary.txt").exists() and not args.force:
        print(f"credentials already in {args.dir}: kept (use --force to rotate them)")
        return 0
    as_root = os.geteuid() == 0
    users = generate(args.dir, args.uid if as_root else None, args.gid if as_root else None, args.system)
    print(f"credentials for {', '.join(users)} written to {args.dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
