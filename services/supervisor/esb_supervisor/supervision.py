"""`esb up`'s restart rules: when a service that died is started again, and when `esb up` gives up.

Pure bookkeeping (no processes, no Zenoh), so the rules are testable with a fake clock; the launcher
does the restarting. Per service, the backoff of esb_runtime.backoff (the simulator's camera process
follows the same rule): the first restart waits 0.5 s, each further one twice as long up to 10 s; a
service that ran 30 s before it died starts over at 0.5 s. More than 5 restarts of one service within
120 s: give up.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Generic, NoReturn, Protocol, TypeVar

from esb_robots.scenario import StackChange
from esb_runtime.backoff import Backoff, BackoffPolicy

ON_FAILURE = ("restart", "stop")  # `esb up --on-failure`


def describe_exit(returncode: int) -> str:
    """'exited with code 3', 'exited (signal 9, SIGKILL)'; Popen gives -N for a death by signal N."""
    if returncode >= 0:
        return f"exited with code {returncode}"
    try:
        name = signal.Signals(-returncode).name
    except ValueError:
        return f"exited (signal {-returncode})"
    return f"exited (signal {-returncode}, {name})"


# What a restart means for the robot and the log, appended to the console line.
CONSEQUENCES = {
    "controller": "the simulator holds the robot meanwhile; the restarted controller's first commands resume it, "
    "and it gets the scenario's tasks and current stack again",
    "simulator": "the simulated robot starts over from its initial state and the simulation clock from 0",
    "franka": "the FR3 stops meanwhile (a reflex without commands); the restarted driver reconnects, and a fault "
    "in force waits for `esb robot recover`",
    "recorder": "recording continues in a new file",
    "router": "the services' data flows peer to peer meanwhile",
    "vision": "the controller suspends the vision task meanwhile",
}


def next_log_path(first: Path) -> Path:
    """The file a restarted recorder writes: run.mcap -> run.1.mcap, run.2.mcap, ... (the first free one;
    the recorder refuses an existing file)."""
    stem = first.name[: -len(".mcap")] if first.name.endswith(".mcap") else first.name
    n = 1
    while (candidate := first.with_name(f"{stem}.{n}.mcap")).exists():
        n += 1
    return candidate


def with_log(command: list[str], path: Path) -> list[str]:
    """The recorder's command line with its --log argument replaced by `path`."""
    out = list(command)
    out[out.index("--log") + 1] = str(path)
    return out


def current_stack(timeline: tuple[StackChange, ...], through: float | None, rejected: list[StackChange]) -> str | None:
    """The stack the scenario has applied by simulation time `through` (None: none yet)."""
    applied = [c for c in timeline if through is not None and c.time <= through and c not in rejected]
    return applied[-1].stack if applied else None


class Supervised(Protocol):
    """What the supervisor needs of a service (launcher.ServiceProcess)."""

    name: str
    started_at: float  # time.monotonic() of its last start

    def died(self) -> bool: ...

    def returncode(self) -> int | None: ...


S = TypeVar("S", bound=Supervised)  # the supervised services' own type (launcher.ServiceProcess)


class GaveUpError(Exception, Generic[S]):
    """A service died once too often (or did not come back): `esb up` stops the system."""

    def __init__(self, service: S, reason: str) -> None:
        super().__init__(reason)
        self.service = service
        self.reason = reason


@dataclass
class _Pending:
    """A service between its death and its return."""

    died_at: float
    due: float  # when to start it again
    started: float | None = None  # when it was started again (None: still waiting)


@dataclass
class Supervisor(Generic[S]):
    """Restarts the services that died without blocking the caller's loop: check() each pass.

    restart(service): start it again (the launcher's part: a new log file for the recorder, say);
    alive(service) -> bool: whether the restarted service is alive yet (a quick check, no waiting);
    back(service): what follows its return (the controller gets the scenario's tasks and stack again);
    emit(line): the console; publish(state, message, counters): the event on status/supervisor."""

    services: Iterable[S]
    restart: Callable[[S], None]
    alive: Callable[[S], bool]
    back: Callable[[S], None]
    emit: Callable[[str], None]
    publish: Callable[[str, str, dict[str, float]], None]
    policy: BackoffPolicy = field(default_factory=BackoffPolicy)
    clock: Callable[[], float] = time.monotonic
    startup_timeout_s: float = 60.0  # a restarted service not alive by then: give up
    trackers: dict[str, Backoff] = field(default_factory=dict)
    pending: dict[str, _Pending] = field(default_factory=dict)

    def check(self) -> None:
        """Notice deaths, start what is due, welcome what is back; raises GaveUpError when `esb up` must stop."""
        for service in self.services:
            now = self.clock()
            pending = self.pending.get(service.name)
            if pending is None:
                if service.died():
                    self._schedule(service, now, now)
            elif pending.started is None:
                if now >= pending.due:
                    self.restart(service)
                    pending.started = self.clock()
            elif service.died():  # died again before it was back
                self._schedule(service, now, pending.died_at)
            elif self.alive(service):
                del self.pending[service.name]
                took = self.clock() - pending.died_at
                restarts = self.trackers[service.name].restarts
                self.emit(f"{service.name} is back, {took:.1f} s after it died (restart {restarts})")
                self.back(service)
                self.publish("running", f"{service.name} restarted ({took:.1f} s)", self.counters())
            elif now - pending.started > self.startup_timeout_s:
                reason = (
                    f"{service.name} not alive {self.startup_timeout_s:g} s after its restart: giving up, "
                    "stopping the system"
                )
                self._give_up(service, reason)

    def away(self, name: str) -> bool:
        """True from a service's death until it is back."""
        return name in self.pending

    def counters(self) -> dict[str, float]:
        out = {f"restarts_{name}": float(t.restarts) for name, t in self.trackers.items()}
        out["restarts"] = float(sum(t.restarts for t in self.trackers.values()))
        return out

    def _schedule(self, service: S, now: float, died_at: float) -> None:
        tracker = self.trackers.setdefault(service.name, Backoff(self.policy))
        code = service.returncode()  # known once it died(); an unknown one is still a death
        what = f"{service.name} {'died' if code is None else describe_exit(code)}"
        delay = tracker.next_delay(now, now - service.started_at)
        if delay is None:
            p = self.policy
            self._give_up(
                service,
                f"{what}; it was restarted {p.max_restarts} times within {p.window_s:g} s: "
                "giving up, stopping the system",
            )
        line = f"{what}; restarting in {delay:g} s (restart {tracker.restarts})"
        consequence = CONSEQUENCES.get(service.name)
        self.emit(f"{line}; {consequence}" if consequence else line)
        self.publish("restarting", line, self.counters())
        self.pending[service.name] = _Pending(died_at, now + delay)

    def _give_up(self, service: S, reason: str) -> NoReturn:
        self.emit(reason)
        self.publish("stopping", reason, self.counters())
        raise GaveUpError(service, reason)
