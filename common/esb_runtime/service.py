"""The skeleton every esb process shares: session, liveliness token, ServiceStatus, stop handling, real time.

    service = Service.open("vision", robot, SessionConfig.from_network())
    if service is None:
        return 1                                  # the reason is printed
    with service:                                 # closes everything in order on the way out
        sub = service.register(latest_value_subscriber(service.session, key))
        while not service.stop.is_set():          # SIGINT, SIGTERM or a gone `esb up`
            ...
            service.status.maybe_publish(time.monotonic(), report)   # report() -> Status

A 3 ms service calls ``service.enter_realtime()`` once it is set up, right before its loop. The
skeleton adds no layer between a service and Zenoh: publishers, subscribers and queryables are
declared on ``service.session`` as in zenoh-python's examples; those registered with the service are
undeclared before its session closes.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import zenoh

from esb_runtime import realtime, topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.session import SessionConfig, declare_publisher, open_session, stop_on_signals

STATUS_PERIOD_S = 0.5  # [s] of wall time between two ServiceStatus reports (2 Hz, topics.SERVICE_STATUS)
# Counter every ServiceStatus carries: the SCHED_FIFO priority the reporting thread runs at, 0 for normal
# scheduling (what the service got, not what it asked for: `esb status` shows it per service).
SCHED_FIFO_COUNTER = "sched_fifo_priority"


@dataclass(frozen=True)
class Status:
    """What a service reports in one esb.ServiceStatus."""

    state: str  # "running", "waiting", "holding", "recording", ...
    message: str = ""  # why it is in that state, or the last problem seen
    counters: Mapping[str, float] = field(default_factory=dict)
    stamp: float = 0.0  # simulation time [s] the report refers to; 0 for a service without one
    seq: int | None = None  # header and attachment seq; None: the publisher numbers its reports 1, 2, ...


class ServiceStatusPublisher:
    """Publishes a service's esb.ServiceStatus on esb/<robot>/status/<service>, with the (seq, stamp, wall_ns)
    attachment every put carries, and the scheduling of the publishing thread (SCHED_FIFO_COUNTER). Polling
    loops call maybe_publish() each pass; it reports once a period."""

    def __init__(
        self, session: zenoh.Session, service: str, robot: str = topics.DEFAULT_ROBOT, period_s: float = STATUS_PERIOD_S
    ) -> None:
        self.service = service
        self.key = topics.service_status_key(service, robot)
        self.period_s = period_s  # [s] of wall time between periodic reports
        self.published = 0  # reports sent so far
        self._publisher = declare_publisher(session, topics.SERVICE_STATUS, self.key)
        self._next_s = 0.0  # time.monotonic() the next periodic report is due: the first call reports at once

    def publish(self, status: Status) -> pb.ServiceStatus:
        """Publish `status` now; returns the message sent."""
        self.published += 1
        seq = self.published if status.seq is None else status.seq
        wall_ns = time.time_ns()
        msg = pb.ServiceStatus(
            header=pb.Header(seq=seq, stamp=status.stamp, wall_ns=wall_ns),
            service=self.service,
            state=status.state,
            message=status.message,
        )
        msg.counters.update({name: float(value) for name, value in status.counters.items()})
        msg.counters[SCHED_FIFO_COUNTER] = float(realtime.current_priority())
        self._publisher.put(msg.SerializeToString(), attachment=topics.attachment(seq, status.stamp, wall_ns))
        return msg

    def due_in_s(self, now: float) -> float:
        """Seconds from `now` (time.monotonic()) until the next periodic report is due; 0 when it is."""
        return max(0.0, self._next_s - now)

    def maybe_publish(self, now: float, report: Callable[[], Status]) -> bool:
        """Publish report() if a period has passed since the last periodic report (`now`: time.monotonic());
        report is only called then. True when it published."""
        if now < self._next_s:
            return False
        self.publish(report())
        self._next_s = now + self.period_s
        return True

    def undeclare(self) -> None:
        """Undeclare the Zenoh publisher."""
        self._publisher.undeclare()


class Declared(Protocol):
    """Anything declared on a session that can be undeclared: subscribers, queryables, publishers."""

    def undeclare(self) -> object:
        """Release the declaration on its session."""


_D = TypeVar("_D", bound=Declared)


class Service:
    """One esb process's Zenoh presence, from start-up to shutdown.

    Created, it has installed stop handling (``stop``: set on SIGINT, SIGTERM or, under `esb up`, when its
    parent is gone; session.on_stop_request), opened the session (``session``), declared the liveliness token
    esb/<robot>/alive/<name> and the ServiceStatus publisher (``status``). Closed (or at the end of a
    ``with`` block), it undeclares what was registered with it (newest first), the status publisher and the
    token, then closes the session. ``name`` is the service's name in the keys; its messages are prefixed
    esb_<name>.
    """

    def __init__(
        self,
        name: str,
        robot: str,
        config: SessionConfig,
        rt_priority: int = 0,
        *,
        status_period_s: float = STATUS_PERIOD_S,
        handle_stop: bool = True,
        announce: bool = True,
    ) -> None:
        """Raises zenoh.ZError when the session cannot be opened. `rt_priority` is the SCHED_FIFO priority
        enter_realtime() applies (0: normal scheduling). `handle_stop=False` leaves signals and the parent
        alone, for a child process its parent ends (the camera process): ``stop`` is then only set by
        the service itself. `announce=False` leaves the liveliness token to announce(), for a service that is
        not ready when its session is (the recorder, until it subscribes)."""
        self.name = name
        self.robot = robot
        self.rt_priority = rt_priority
        self.stop = stop_on_signals() if handle_stop else threading.Event()
        self.session = open_session(config)
        self._declared: list[Declared] = []
        self.token: zenoh.LivelinessToken | None = None
        try:
            if announce:
                self.announce()
            self.status = ServiceStatusPublisher(self.session, name, robot, status_period_s)
        except BaseException:
            self.session.close()
            raise

    @classmethod
    def open(
        cls,
        name: str,
        robot: str,
        config: SessionConfig,
        rt_priority: int = 0,
        *,
        status_period_s: float = STATUS_PERIOD_S,
        handle_stop: bool = True,
        announce: bool = True,
    ) -> Service | None:
        """The Service, or None after printing why the session cannot be opened (the caller exits with 1)."""
        try:
            return cls(
                name,
                robot,
                config,
                rt_priority,
                status_period_s=status_period_s,
                handle_stop=handle_stop,
                announce=announce,
            )
        except zenoh.ZError as exc:
            print(
                f"esb_{name}: error: cannot open the Zenoh session ({exc}); check --connect, the system file's "
                "network.router and ESB_ZENOH_CONFIG",
                file=sys.stderr,
            )
            return None

    def announce(self) -> None:
        """Declare the liveliness token esb/<robot>/alive/<name>: `esb up` counts the service as started from
        then on (and plays the scenario once all are), so what the service must not miss is declared before."""
        if self.token is None:
            self.token = self.session.liveliness().declare_token(topics.liveliness_key(self.name, self.robot))

    def register(self, declared: _D) -> _D:
        """Have `declared` undeclared when the service closes, before its session; returns it.

        A subscriber with a Python callback must be: its callback thread can otherwise keep the process
        from exiting after the session has closed (seen with the simulator's command subscriber)."""
        self._declared.append(declared)
        return declared

    def enter_realtime(self) -> realtime.RealtimeResult:
        """Quiet the GC and raise every thread to the service's rt_priority, and say so (realtime.enter_loop).
        Call it once set up, right before the loop: processes started later must not inherit SCHED_FIFO."""
        return realtime.enter_loop(self.name, self.rt_priority)

    def close(self) -> None:
        """Undeclare the registered entities (newest first), the status publisher and the token; close the
        session. The session is closed even when an undeclaration fails."""
        try:
            while self._declared:
                self._declared.pop().undeclare()
            self.status.undeclare()
            if self.token is not None:
                self.token.undeclare()
        finally:
            self.session.close()

    def __enter__(self) -> Service:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
