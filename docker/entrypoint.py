"""Entrypoint of every esb container: starts as root, does the one privileged thing a service needs, then
runs the service as ESB_UID:ESB_GID (default 1000:1000) with no other privilege.

    python /opt/esb-docker/entrypoint.py [--realtime] [--own-dir DIR] -- COMMAND [ARG...]

As root (the compose file starts the containers as uid 0 with every capability dropped but the few listed
per service):
  --own-dir DIR  DIR (the recorder's /logs bind mount) is made writable by ESB_UID:ESB_GID: when it is
                 not (a `mkdir -p logs` as root, or a folder Docker created itself), its owner is changed,
                 and a line says so. Needs CAP_CHOWN.
  --realtime     the service's user keeps CAP_SYS_NICE and CAP_IPC_LOCK as ambient capabilities, so the
                 service itself can enter SCHED_FIFO and lock its memory (esb_runtime.realtime) when its
                 loop starts; a container without them (no cap_add) runs on with normal scheduling, and
                 the service says why. Needs CAP_SETPCAP.
  --fifo N       (with --realtime) the command starts in SCHED_FIFO N, for a program that does not enter
                 it itself (the router: its forwarding is part of every cycle's round trip); refused,
                 it starts with normal scheduling and a line says why.
Then it re-runs itself as the user (setpriv, util-linux), which checks that the service's Zenoh
credentials are readable, waits until the router's port (the system file's network.router, $ESB_CONFIG;
not with --no-wait) answers (so that `docker compose up` needs no
health-gated start order, which hides a failing service's reason), and executes COMMAND.
Started as another user (compose `user:` set), it skips the privileged part and says so.
"""

from __future__ import annotations

import argparse
import os
import socket
import stat
import sys
import time
from pathlib import Path

CAP_SYS_NICE = 23  # linux/capability.h
CAP_IPC_LOCK = 14
CAP_SETPCAP = 8
ROUTER_WAIT_REPORT_S = 10.0  # [s] between two "waiting for the router" lines
USER_PHASE = "--as-user"


def say(text: str) -> None:
    print(f"{_name()}: {text}", file=sys.stderr, flush=True)


def _name() -> str:
    return "esb entrypoint"  # compose prefixes each line with the service's name


def _ids() -> tuple[int, int]:
    try:
        return int(os.environ.get("ESB_UID", "1000")), int(os.environ.get("ESB_GID", "1000"))
    except ValueError:
        raise SystemExit(f"{_name()}: error: ESB_UID/ESB_GID must be numbers") from None


def _bounding_caps() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("CapBnd:"):
            return int(line.split()[1], 16)
    return 0


def writable_by(st: os.stat_result, uid: int, gid: int) -> bool:
    """Whether a folder with this stat is writable (and searchable) by uid:gid, without supplementary groups."""
    if uid == 0:
        return True
    if st.st_uid == uid:
        return bool(st.st_mode & stat.S_IWUSR and st.st_mode & stat.S_IXUSR)
    if st.st_gid == gid:
        return bool(st.st_mode & stat.S_IWGRP and st.st_mode & stat.S_IXGRP)
    return bool(st.st_mode & stat.S_IWOTH and st.st_mode & stat.S_IXOTH)


def own_dir(directory: Path, uid: int, gid: int) -> None:
    """Make `directory` writable by uid:gid, changing its owner if needed (its contents are left alone)."""
    host = "the host folder mounted there, ./logs by default"
    try:
        st = directory.stat()
    except OSError as exc:
        raise SystemExit(f"{_name()}: error: {directory} (host: {host}): {exc.strerror}") from None
    if writable_by(st, uid, gid):
        return
    try:
        os.chown(directory, uid, gid)
    except OSError as exc:
        raise SystemExit(
            f"{_name()}: error: {directory} (host: {host}) belongs to {st.st_uid}:{st.st_gid} and is not writable "
            f"by uid {uid}, and its owner cannot be changed here ({exc.strerror}): run "
            f"`sudo chown {uid}:{gid}` on it, or set ESB_UID/ESB_GID to its owner"
        ) from None
    say(f"{directory} (host: {host}) belonged to {st.st_uid}:{st.st_gid}: its owner is now {uid}:{gid}")


def drop_privileges(args: argparse.Namespace, command: list[str]) -> None:
    """Re-run this script as uid:gid through setpriv, with the real-time capabilities kept if asked."""
    uid, gid = _ids()
    setpriv = ["setpriv", f"--reuid={uid}", f"--regid={gid}", "--clear-groups"]
    if args.realtime:
        bounding = _bounding_caps()
        needed = ((CAP_SYS_NICE, "SYS_NICE"), (CAP_SETPCAP, "SETPCAP"))
        missing = [name for bit, name in needed if not bounding >> bit & 1]
        if missing:
            say(f"no {', '.join(missing)} in this container (cap_add): the service runs with normal scheduling")
        else:
            caps = "+sys_nice" + (",+ipc_lock" if bounding >> CAP_IPC_LOCK & 1 else "")
            setpriv += [f"--inh-caps={caps}", f"--ambient-caps={caps}", f"--bounding-set=-all,{caps}"]
    if not args.realtime:
        setpriv.append("--bounding-set=-all")
    fifo = [f"--fifo={args.fifo}"] if args.fifo else []
    me = [sys.executable, os.path.abspath(__file__), USER_PHASE, *fifo, *(["--no-wait"] if args.no_wait else [])]
    os.execvp("setpriv", [*setpriv, "--", *me, "--", *command])


def check_credentials() -> None:
    config = os.environ.get("ESB_ZENOH_CONFIG")
    if not config:
        return
    secrets = "the credentials folder, ./docker/secrets by default"
    try:
        Path(config).read_bytes()
    except FileNotFoundError:
        raise SystemExit(
            f"{_name()}: error: no Zenoh credentials at {config} (host: {secrets}/<service>/): "
            "run `python3 docker/gen_credentials.py` first"
        ) from None
    except PermissionError:
        uid, gid = _ids()
        raise SystemExit(
            f"{_name()}: error: {config} (host: {secrets}/<service>/) is not readable by uid {uid}: generate "
            f"the credentials as root or as that user (ESB_UID={uid} ESB_GID={gid} python3 docker/gen_credentials.py"
            " --force)"
        ) from None


def router_address() -> tuple[str, int] | None:
    """host, port of the system file's network.router ($ESB_CONFIG), None when it is not a tcp/ endpoint; a bad
    file is the service's to report."""
    from esb_config.load import CONFIG_ENV, SystemFileError, load
    from esb_config.models import System

    path = os.environ.get(CONFIG_ENV)
    try:  # the system's network section, one for every robot of a fleet
        endpoint = (load(path) if path else System()).network.router
    except SystemFileError:
        return None
    proto, _, address = endpoint.strip().partition("/")
    host, _, port = address.rpartition(":")
    return (host, int(port)) if proto == "tcp" and host and port.isdigit() else None


def wait_for_router() -> None:
    address = router_address()
    if address is None:
        return
    reported = 0.0
    while True:
        try:
            with socket.create_connection(address, timeout=2.0):
                return
        except OSError as exc:
            now = time.monotonic()
            if now - reported >= ROUTER_WAIT_REPORT_S:
                say(f"waiting for the router at {address[0]}:{address[1]} ({exc.strerror or exc})")
                reported = now
            time.sleep(0.5)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="entrypoint.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--realtime", action="store_true", help="keep CAP_SYS_NICE and CAP_IPC_LOCK for the user")
    parser.add_argument("--own-dir", type=Path, metavar="DIR", help="make DIR writable by ESB_UID:ESB_GID")
    parser.add_argument("--fifo", type=int, default=0, metavar="N", help="start COMMAND in SCHED_FIFO N")
    parser.add_argument("--no-wait", action="store_true", help="do not wait for the router (the router itself)")
    parser.add_argument(USER_PHASE, action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("no command given")
    if not args.as_user:
        if os.geteuid() == 0:
            if args.own_dir is not None:
                own_dir(args.own_dir, *_ids())
            drop_privileges(args, command)
        say(f"started as uid {os.geteuid()}, not root: ownership and real-time capabilities left as they are")
    check_credentials()
    if not args.no_wait:
        wait_for_router()
    if args.fifo:
        enter_fifo(args.fifo)
    os.execvp(command[0], command)


def enter_fifo(priority: int) -> None:
    """SCHED_FIFO `priority` for this process, inherited by the command and every thread it starts."""
    from esb_runtime import realtime

    result = realtime.make_realtime(priority, lock_memory=False)
    say(f"the command starts with {result.describe()}")


if __name__ == "__main__":
    main(sys.argv[1:])
