"""Zenoh session configuration and publisher QoS for every esb service, and the one connection helper every
service and every `esb` command opens its session with.

Sessions are peers connected to a router (`esb router`); multicast scouting is off. Where a session connects,
listens and in which mode comes from the system file's `network` section (esb_config.models.NetworkSettings:
the router's endpoint, the mode, secure mode), over which --connect / --listen / --mode flags win
(add_connection_arguments, session_config). The one environment variable is ESB_ZENOH_CONFIG: a Zenoh JSON5
file (a service's credentials, `esb up --secure` and the Docker deployment) whose settings the others are
written over; its own mode is kept unless one is given.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import functools
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import zenoh

from esb_config.models import DEFAULT_ROUTER, LOCKSTEP_SESSION_MODE, NetworkSettings
from esb_runtime.topics import Qos, Topic

CREDENTIALS_ENV = "ESB_ZENOH_CONFIG"  # a Zenoh JSON5 file: credentials and TLS (the one session variable)
MODES = ("peer", "client")


def parse_endpoints(values: str | Iterable[str] | None) -> list[str] | None:
    """Zenoh endpoints from a flag that may repeat (`action="append"`) or an environment variable, each value
    a comma-separated list; blanks are dropped. None when not given, so that the network section's endpoints
    apply; an explicit empty value gives [] (no endpoints)."""
    if values is None:
        return None
    if isinstance(values, str):
        values = [values]
    return [e.strip() for v in values for e in v.split(",") if e.strip()]


LOSSLESS_LEASE_MS = 30_000  # [ms] how long a lossless session's link may stay silent (a reader busy writing)
LOSSLESS_WAIT_US = 60_000_000  # [us] how long a lossless session's blocked queue waits before closing the link
# The camera's topics drop even in lockstep (declare_publisher), but a lossless session queues more of them and
# waits longer for room before it drops one: with Zenoh's 2 batches (an image is 4) and 1 ms, 21 of 144 frames
# were dropped on their way to vision under compose (vision's receiving thread starved for a few ms by the
# loops in SCHED_FIFO), and a frame's detection the controller then waited for never came: not deterministic.
LOSSLESS_DATA_QUEUE_BATCHES = 16  # [64 KiB batches] of the data priority: 4 raw images (Zenoh's maximum)
LOSSLESS_DROP_WAIT_US = 100_000  # [us] for room in a full queue before a sample is dropped (Zenoh's: 1000)


@dataclass
class SessionConfig:
    """How a service's Zenoh session is opened: mode, endpoints, an optional JSON5 file, scouting, lease."""

    mode: str | None = "peer"  # "peer", "client" or "router"; None: the config file's own (else peer)
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    config_file: str | None = None
    multicast_scouting: bool = False
    lease_ms: int = 1000  # [ms] bounds how long a frozen peer looks alive
    # Lossless (lockstep): a session that waits on a slow reader must not be given up for
    # it. A reader's full receive channel stops its Zenoh thread from reading the link; with the 1 s lease the
    # other side then closed the link (seconds of samples lost on a starved machine), and a queue blocked for
    # Zenoh's 5 s (block/wait_before_close) closes it too.
    lossless: bool = False
    # The longest wait between attempts to reach a `connect` endpoint again [ms wall time]; None: Zenoh's (4 s).
    # A host's router gets 1 s (esb_supervisor.router): a link back up is found within a second.
    retry_max_ms: int | None = None

    @classmethod
    def from_network(
        cls,
        network: NetworkSettings | None = None,
        *,
        lockstep: bool = False,
        mode: str | None = None,
        connect: list[str] | None = None,
        listen: list[str] | None = None,
    ) -> SessionConfig:
        """The session of a service or an `esb` command in the system whose network section is `network` (None:
        the default one): connected to its router (or `connect`), listening on `listen`, a client of the router
        in lockstep and secure runs, lossless in lockstep; `mode` wins over all of that. With ESB_ZENOH_CONFIG
        (credentials) and no mode given, the file's own mode holds."""
        network = network or NetworkSettings()
        config_file = os.environ.get(CREDENTIALS_ENV) or None
        if mode is None:
            if lockstep or network.secure:
                mode = LOCKSTEP_SESSION_MODE
            elif config_file is None or network.mode != "peer":
                mode = network.mode
        return cls(
            mode=mode,
            connect=connect if connect is not None else ([] if mode == "router" else [network.router]),
            listen=listen or [],
            config_file=config_file,
            multicast_scouting=network.multicast_scouting,
            lease_ms=network.lease_ms,
            lossless=lockstep,
        )

    def to_zenoh(self) -> zenoh.Config:
        """The zenoh.Config: the file's settings (if any) with this configuration's values written over them."""
        conf = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        if self.mode is not None or not self.config_file:
            conf.insert_json5("mode", json.dumps(self.mode or "peer"))
        if self.connect:
            conf.insert_json5("connect/endpoints", json.dumps(self.connect))
        if self.listen:
            conf.insert_json5("listen/endpoints", json.dumps(self.listen))
        if self.retry_max_ms is not None:
            retry = {"period_init_ms": min(250, self.retry_max_ms), "period_max_ms": self.retry_max_ms}
            conf.insert_json5("connect/retry", json.dumps({**retry, "period_increase_factor": 2.0}))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        conf.insert_json5("transport/link/tx/lease", json.dumps(LOSSLESS_LEASE_MS if self.lossless else self.lease_ms))
        if self.lossless:
            queue = "transport/link/tx/queue"
            conf.insert_json5(f"{queue}/congestion_control/block/wait_before_close", json.dumps(LOSSLESS_WAIT_US))
            conf.insert_json5(f"{queue}/congestion_control/drop/wait_before_drop", json.dumps(LOSSLESS_DROP_WAIT_US))
            conf.insert_json5(f"{queue}/size/data", json.dumps(LOSSLESS_DATA_QUEUE_BATCHES))
        return conf


def open_session(config: SessionConfig | None = None) -> zenoh.Session:
    """A Zenoh session opened with `config` (default: SessionConfig.from_network()); raises zenoh.ZError.

    Zenoh's own log goes to stderr at level error, or as $RUST_LOG says (e.g. RUST_LOG=zenoh=warn): a session
    the router closed (a lease that expired, a blocked queue given up) is otherwise silent."""
    _init_zenoh_log()
    return zenoh.open((config or SessionConfig.from_network()).to_zenoh())


@functools.cache
def _init_zenoh_log() -> None:
    zenoh.init_log_from_env_or("error")


# Qos -> (express, priority). In real time every topic drops on congestion: a publisher never blocks on a slow
# reader. A lockstep run is lossless instead (declare_publisher's `lossless`).
_QOS: dict[Qos, tuple[bool, zenoh.Priority]] = {
    Qos.REALTIME: (True, zenoh.Priority.REAL_TIME),
    Qos.DATA: (False, zenoh.Priority.DATA),
    Qos.STATUS: (False, zenoh.Priority.DATA_HIGH),
}


def declare_publisher(session: zenoh.Session, topic: Topic, key: str, *, lossless: bool = False) -> zenoh.Publisher:
    """A publisher on `key` with the express flag and priority of the topic's Qos.

    It drops a sample on congestion, unless `lossless` (the services in lockstep) and the topic is one of the
    3 ms loop's (Qos.REALTIME: states, commands, controller statuses, tag detections): then the put waits until
    every queue on the way has room, the router's towards each subscriber included, since the congestion control
    travels with the sample. A lockstep run is not paced by the wall clock, so a slow reader (the recorder on a
    loaded machine) slows the run down instead of losing samples: its recording is complete. Zenoh's router and
    sessions queue only 2 batches per priority and drop after 1 ms (`transport/link/tx/queue`), which a loaded
    machine exceeds all the time: a lockstep recording kept 283 of 2,773 states that way.

    Camera images, calibration and transforms still drop: a reader cut off the network holds a waiting sample for
    Zenoh's 5 s (`congestion_control/block/wait_before_close`) before the router gives it up, and vision cut off
    in a Docker test stalled the whole run that long. Their readers take them from channels that never make Zenoh
    wait (vision's ring, the recorder's FIFO), so they do not drop for a slow reader."""
    express, priority = _QOS[topic.qos]
    block = lossless and topic.qos is Qos.REALTIME
    congestion = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
    return session.declare_publisher(key, express=express, priority=priority, congestion_control=congestion)


def latest_value_subscriber(session: zenoh.Session, key: str) -> zenoh.Subscriber:
    """A subscriber the loop polls with try_recv(); it keeps only the newest sample, never blocks.

    A ring channel, not a Python callback: a callback runs on a thread of its own and needs the GIL
    for every sample, which the 3 ms loops cannot afford (measured: esb_controller.schedule)."""
    return session.declare_subscriber(key, zenoh.handlers.RingChannel(1))


class StampedLatest:
    """The newest sample and the wall time (time.time_ns) it arrived, for latency accounting (the simulator's
    command round trip). The callback only appends to a one-slot deque, atomic under the GIL; the stamp is
    taken once the callback holds the GIL, so it is the arrival as this process's Python sees it."""

    def __init__(self, session: zenoh.Session, key: str):
        self._slot: collections.deque[tuple[int, zenoh.Sample]] = collections.deque(maxlen=1)
        self._subscriber = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self._slot.append((time.time_ns(), sample))

    def try_recv(self) -> tuple[int, zenoh.Sample] | None:
        """(arrival wall time [ns], sample) of the newest sample not taken yet, or None; never blocks."""
        try:
            return self._slot.popleft()
        except IndexError:
            return None

    def undeclare(self) -> None:
        """Undeclare the subscriber (its callback thread ends)."""
        self._subscriber.undeclare()


class PolledLatest:
    """StampedLatest's interface on a ring channel: no Python callback, so a sample never waits for the GIL of a
    loop that polls without pause (the lockstep simulator); the stamp is when the poll took it, which is its
    arrival as long as the loop polls without pause."""

    def __init__(self, session: zenoh.Session, key: str):
        self._subscriber = session.declare_subscriber(key, zenoh.handlers.RingChannel(1))

    def try_recv(self) -> tuple[int, zenoh.Sample] | None:
        """(the time it was taken [ns], sample) of the newest sample not taken yet, or None; never blocks."""
        sample = self._subscriber.try_recv()
        return None if sample is None else (time.time_ns(), sample)

    def undeclare(self) -> None:
        """Undeclare the subscriber."""
        self._subscriber.undeclare()


PARENT_ENV = "ESB_PARENT_PID"  # set by `esb up` for the services it starts
PARENT_POLL_S = 0.2  # [s] how often watch_parent looks


def stop_on_signals() -> threading.Event:
    """An event set when the service is asked to stop (on_stop_request): service loops run until it is
    set, then close cleanly."""
    stop = threading.Event()
    on_stop_request(stop.set)
    return stop


def on_stop_request(stop: Callable[[], object]) -> None:
    """What stops a service, in one place: SIGINT, SIGTERM, or the `esb up` that started it being gone
    (watch_parent). `stop` runs once per request and must only flag the loop to end."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop())
    watch_parent(stop)


def watch_parent(on_gone: Callable[[], object]) -> None:
    """Call on_gone() once the process named by ESB_PARENT_PID is no longer this one's parent.

    `esb up` starts each service in a session of its own (so one Ctrl-C does not hit them all at once) and
    stops them itself; killed with SIGKILL it cannot, and its services would run on, the simulator and
    controller at real-time priority. Watching the parent id needs no signal and works on every POSIX
    system. Nothing happens without the variable (a service started by hand, or in a container)."""
    value = os.environ.get(PARENT_ENV)
    if not value:
        return
    try:
        parent = int(value)
    except ValueError:
        print(f"{_process_name()}: ignoring {PARENT_ENV}={value!r} (not a process id)", file=sys.stderr, flush=True)
        return

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        on_gone()
        with contextlib.suppress(OSError):  # our output went to the parent: most likely a broken pipe now
            print(
                f"{_process_name()}: the esb up that started it (pid {parent}) is gone; stopping",
                file=sys.stderr,
                flush=True,
            )

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _process_name() -> str:
    argv = sys.orig_argv  # python -m esb_controller ...: the module's name
    return argv[argv.index("-m") + 1] if "-m" in argv[:-1] else os.path.basename(sys.argv[0])


def positive_float(text: str) -> float:
    """argparse type of a number > 0 (rates, periods, sizes, weights): the one such check every service shares."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be positive")
    return value


def add_connection_arguments(parser: argparse.ArgumentParser, *, listen: bool = True) -> None:
    """--connect, --listen and --session-mode, the same way for every service and `esb` command (as zenoh-python's
    examples share one add_config_arguments); session_config() reads them."""
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="Zenoh endpoint(s) to connect to, repeatable or comma-separated (default: the system file's "
        f"network.router, {DEFAULT_ROUTER})",
    )
    if listen:
        parser.add_argument(
            "--listen", action="append", metavar="ENDPOINT", help="Zenoh endpoint(s) to listen on (default: none)"
        )
    parser.add_argument(
        "--session-mode",
        choices=MODES,
        help="Zenoh session mode (default: the system file's network.mode; client in lockstep and secure runs)",
    )


def session_config(
    args: argparse.Namespace, network: NetworkSettings | None = None, *, lockstep: bool = False
) -> SessionConfig:
    """The session the flags of add_connection_arguments ask for, over the network section (None: the default)."""
    return SessionConfig.from_network(
        network,
        lockstep=lockstep,
        mode=getattr(args, "session_mode", None),
        connect=parse_endpoints(getattr(args, "connect", None)),
        listen=parse_endpoints(getattr(args, "listen", None)),
    )
