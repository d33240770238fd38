"""Generate the Zenoh credentials and the router's access control for one docker compose deployment.

    python3 docker/gen_credentials.py [--dir docker/secrets] [--uid 1000 --gid 1000] [--force]

Writes, under --dir (git-ignored, never committed):
  router/zenoh.json5      the router's session config: user/password dictionary and access_control
  router/dictionary.txt   user:password, one line per service
  <service>/zenoh.json5   each service's session config with its own user and password
Each container mounts only its own folder. Every session must authenticate (usrpwd), so every admitted
session has one of these user names; the ACL is deny-by-default and allows:
  everyone:    publish/subscribe/liveliness on esb/**, queries on the simulator's request key, replies;
  controller:  the only publisher of esb/<robot>/joint_command and the only server of stack requests
               (explicit denials for all others);
  supervisor:  the only one that may query esb/<robot>/controller/request (stack and task changes).
A query on a wider key expression (esb/**) matches no allowance and is refused too.
Rotate: run again with --force, then `docker compose up -d --force-recreate` (the router reads the
dictionary at start, so every service must restart with its new password).
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
from pathlib import Path

SERVICES = ("simulator", "vision", "controller", "recorder", "supervisor")
ROUTER_LISTEN = "tcp/0.0.0.0:7447"
CONFIG_DIR = "/etc/esb/zenoh"  # where compose mounts each service's folder
# Allowing a key expression also covers the exact keys under it; a query on a wider expression
# (e.g. esb/**) matches no allow rule, so deny-by-default refuses it.
EVERYONE_KEYS = ["esb/**"]
JOINT_COMMAND = "esb/*/joint_command"
CONTROLLER_REQUEST = "esb/*/controller/request"
SIMULATOR_REQUEST = "esb/*/simulator/request"
PUBSUB = ["put", "delete", "declare_subscriber", "declare_queryable", "reply",
          "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def access_control(services: tuple[str, ...] = SERVICES) -> dict:
    not_controller = [s for s in services if s != "controller"]

    def rule(rid: str, permission: str, flows: list[str], messages: list[str], keys: list[str]) -> dict:
        return {"id": rid, "permission": permission, "flows": flows, "messages": messages, "key_exprs": keys}

    both = ["ingress", "egress"]  # deny-by-default filters what the router sends as well as what it receives
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            rule("esb_data", "allow", both, PUBSUB, EVERYONE_KEYS),
            rule("simulator_requests", "allow", both, ["query"], [SIMULATOR_REQUEST]),
            rule("stack_requests_in", "allow", ["ingress"], ["query"], [CONTROLLER_REQUEST]),
            rule("stack_requests_out", "allow", ["egress"], ["query"], [CONTROLLER_REQUEST]),
            # Explicit denials win over the allowance of esb_data.
            rule("no_joint_command", "deny", ["ingress"], ["put", "delete"], [JOINT_COMMAND]),
            rule("no_controller_impostor", "deny", ["ingress"], ["declare_queryable"], [CONTROLLER_REQUEST]),
        ],
        "subjects": [
            {"id": "services", "usernames": list(services)},
            {"id": "supervisor", "usernames": ["supervisor"]},
            {"id": "controller", "usernames": ["controller"]},
            {"id": "not_controller", "usernames": not_controller},
        ],
        "policies": [
            {"rules": ["esb_data", "simulator_requests"], "subjects": ["services"]},
            {"rules": ["stack_requests_in"], "subjects": ["supervisor"]},
            {"rules": ["stack_requests_out"], "subjects": ["controller"]},
            {"rules": ["no_joint_command", "no_controller_impostor"], "subjects": ["not_controller"]},
        ],
    }


def router_config() -> dict:
    # Services are clients: the router forwards (and so filters) everything; nothing is gossiped.
    return {
        "mode": "router",
        "listen": {"endpoints": [ROUTER_LISTEN]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": f"{CONFIG_DIR}/dictionary.txt"}}},
        "access_control": access_control(),
    }


def service_config(user: str, password: str) -> dict:
    return {
        "mode": "client",
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": user, "password": password}}},
    }


def _write(path: Path, text: str, uid: int | None, gid: int | None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    path.write_text(text)
    path.chmod(0o600)
    if uid is not None:  # root writes for the containers' user; others keep their own ownership
        os.chown(path, uid, gid if gid is not None else uid)
        os.chown(path.parent, uid, gid if gid is not None else uid)


def generate(out: Path, uid: int | None = None, gid: int | None = None) -> dict[str, str]:
    passwords = {s: secrets.token_urlsafe(24) for s in SERVICES}
    header = "// Generated by docker/gen_credentials.py for this deployment. Secret: never commit.\n"
    _write(out / "router" / "zenoh.json5", header + json.dumps(router_config(), indent=2) + "\n", uid, gid)
    _write(out / "router" / "dictionary.txt", "".join(f"{u}:{p}\n" for u, p in passwords.items()), uid, gid)
    for user, password in passwords.items():
        _write(out / user / "zenoh.json5", header + json.dumps(service_config(user, password), indent=2) + "\n",
               uid, gid)
    return passwords


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dir", type=Path, default=Path(__file__).resolve().parent / "secrets")
    parser.add_argument("--uid", type=int, default=int(os.environ.get("ESB_UID", "1000")),
                        help="owner of the files when run as root (the containers' user, default $ESB_UID or 1000)")
    parser.add_argument("--gid", type=int, default=int(os.environ.get("ESB_GID", "1000")))
    parser.add_argument("--force", action="store_true", help="replace existing credentials (rotation)")
    args = parser.parse_args(argv)
    if (args.dir / "router" / "dictionary.txt").exists() and not args.force:
        print(f"credentials already in {args.dir}: kept (use --force to rotate them)")
        return 0
    as_root = os.geteuid() == 0
    generate(args.dir, args.uid if as_root else None, args.gid if as_root else None)
    print(f"credentials for {', '.join(SERVICES)} written to {args.dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
