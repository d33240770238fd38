"""`esb up`: starts every service as its own process, plays a scenario, stops them all cleanly.

Each service runs in its own process group (Ctrl-C reaches only `esb up`, which then stops them in
order: SIGINT, then SIGTERM, then SIGKILL). Their output is printed prefixed by the service name.
`esb up [-f FILE] [flags]` resolves the system once (esb_config: the file, else the built-in default, each flag
over its field), writes it as the run's system.json (beside the log, else in a temporary folder) and starts
every service with `--config <system.json> --robot NAME`: each reads its section from there, the network
section included. The simulator is not given --until (it would stop by itself, racing the scenario's end):
`esb up` stops every service at the end.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import errno
import os
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from esb_config.load import CONFIG_ENV, SystemFileError, load, override, to_json
from esb_config.models import DEFAULT_RT_PRIORITY, Robot, System
from esb_config.resolve import resolve
from esb_robots import arm_scenario, scenario
from esb_robots.arm import Arm
from esb_robots.catalog import SHIPPED, load_arm, model_names
from esb_robots.description import DescriptionError
from esb_runtime import client, realtime, topics
from esb_runtime.commands import CliError
from esb_runtime.modes import MODES
from esb_runtime.service import ServiceStatusPublisher, Status
from esb_runtime.session import PARENT_ENV, SessionConfig, open_session, parse_endpoints
from esb_supervisor import secure, supervision
from esb_supervisor.hosts import Hosts, require_root
from esb_supervisor.player import ScenarioPlayer

DRIVERS = ("simulator", "franka")  # robots[].driver (esb_config.models.Robot)
STARTUP_TIMEOUT_S = 60.0  # the simulator builds its model and renderer before it is alive
STOP_STEPS = ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0))
TAIL_LINES = 20
# In lockstep every session is a client of the router, so that all samples take one route, through the router:
# peers link to each other directly (gossip), and on a loaded machine those links came and went during a run,
# losing seconds of samples each time (a lockstep recording missed 1,919 of 2,656 states in two gaps). Through the
# router nothing was lost, and the run was no slower (15 s of simulation in 10.0 s with --secure's client
# sessions against 10.7 s as peers, without the camera). (esb_config.models.LOCKSTEP_SESSION_MODE)


@dataclass(frozen=True)
class UpOptions:
    """One run of `esb up`: the resolved system (one robot, its model and scenario as the services are told
    them), the scenario played, and where the run's files are."""

    system: System
    scenario: Path  # the scenario file played, attached to the log
    log: Path | None = None  # the recorder's file; None: no recorder
    config: Path = Path("system.json")  # the run's system file every service reads (written by run_up)
    secure: Path | None = None  # --secure: this run's credentials folder (esb_supervisor.secure); None: open
    index: int = 0  # which of the system's robots this run is (a fleet: one UpOptions per robot)
    join: bool = False  # --join: the router runs already (another `esb up`'s); start none
    hosts: Hosts | None = None  # several hosts: their network namespaces (esb_supervisor.hosts); None: this one

    @property
    def robot_section(self) -> Robot:
        return self.system.robots[self.index]

    @property
    def fleet(self) -> bool:  # several robots in the system: credentials, logs and labels per robot
        return len(self.system.robots) > 1

    @property
    def robot(self) -> str:
        return str(self.robot_section.name)

    @property
    def router(self) -> str:  # the endpoint the router listens on and every service connects to
        return self.system.network.router

    @property
    def lockstep(self) -> bool:
        return self.system.run.lockstep

    @property
    def until(self) -> float:  # [s of simulation]
        return self.system.run.until or 0.0

    @property
    def on_failure(self) -> str:
        return self.system.run.on_failure

    @property
    def camera(self) -> bool:
        return self.robot_section.camera.enabled


def service_commands(opts: UpOptions) -> dict[str, list[str]]:
    """The command line of every service, in start order: each takes its section of the run's system file.
    The router is the first robot's (one per system), and none when joining a running one (--join)."""
    py = [sys.executable, "-m"]
    section = ["--config", str(opts.config), "--robot", opts.robot]
    commands: dict[str, list[str]] = {}
    if opts.hosts is not None:
        return _host_commands(opts, py, section)
    if opts.index == 0 and not opts.join:
        commands["router"] = [*py, "esb_supervisor", "router", *section, "--listen", opts.router]
    return {**commands, **_robot_commands(opts, py, section)}


def _robot_commands(opts: UpOptions, py: list[str], section: list[str]) -> dict[str, list[str]]:
    """The robot's own services' command lines (all but the router), in start order."""
    commands: dict[str, list[str]] = {}
    if opts.log is not None or opts.system.recorder.foxglove:  # --foxglove without a log still records, in logs/
        log = [] if opts.log is None else ["--log", str(opts.log)]
        # Its own robot's keys: in a fleet, or beside another system (--join), one file per robot; with --secure
        # a subscription wider than its robot's keys would be refused (esb_supervisor.secure).
        keys = ["--keys", f"esb/{opts.robot}/**"]
        commands["recorder"] = [*py, "esb_recorder", *section, *keys, "--attach", str(opts.scenario), *log]
    # The 3 ms loops preempt camera, vision, recorder and router (esb_runtime.realtime); the simulator,
    # standing in for the robot, one level above the controller (run.rt_priority, read by each).
    # The robot side (robots[].driver): esb-stack's simulator, or in its place the FR3 driver (esb_franka).
    if opts.robot_section.driver == "franka":
        commands[topics.FRANKA_SERVICE] = [*py, "esb_franka", *section]
    else:
        commands["simulator"] = [*py, "esb_simulator", *section]
    if opts.camera:
        commands["vision"] = [*py, "esb_vision", *section]
    # The scenario's safety section (the robot's hard limits) is the controller's start-up configuration
    # (robots[].scenario): fixed, no request can remove it; the player adds the rest.
    commands["controller"] = [*py, "esb_controller", *section]
    return commands


def _host_commands(opts: UpOptions, py: list[str], section: list[str]) -> dict[str, list[str]]:
    """service_commands() of a system of several hosts: the first robot's run also starts a router-<host> in each
    host's namespace, listening on the host's address, each connected to the hub's router (esb_config.models.System.hub,
    retrying); every service runs in its host's namespace (robots[].host, the controller's
    robots[].controller_host) as a client of that host's router."""
    assert opts.hosts is not None
    port = opts.router.rpartition(":")[2]
    endpoint = {name: f"tcp/{h.address}:{port}" for name, h in opts.hosts.hosts.items()}
    commands: dict[str, list[str]] = {}
    if opts.index == 0 and not opts.join:
        centre = opts.system.hub()
        delays = {h.name: h.link_delay_ms for h in opts.system.hosts}
        # --secure: the routers link over WebSocket on the next port (esb_supervisor.secure.ROUTER_LINK_PROTOCOL)
        link = endpoint[centre]
        if opts.system.network.secure:
            link = f"{secure.ROUTER_LINK_PROTOCOL}/{opts.hosts[centre].address}:{int(port) + 1}"
        for name, host in opts.hosts.hosts.items():
            # A star: every other host's router connects to the hub's (retrying when it is gone). A full mesh of
            # three did not always carry a robot's data again after a host's link came back (the routers
            # reconnected, the controller's subscriptions were not routed again: 2 of 5 partition runs).
            link_flags = [] if name == centre else ["--connect", link]
            if name == centre and link != endpoint[centre]:
                link_flags = ["--listen", link]
            if delays[name] > 0:  # a host far away (hosts[].link_delay_ms): a relay in its router
                link_flags += ["--link-delay-ms", f"{delays[name]:g}"]
            router_name = secure.host_router(name)
            router = [*py, "esb_supervisor", "router", *section, "--name", router_name, "--listen", endpoint[name]]
            commands[router_name] = host.exec([*router, *link_flags])
    robot = opts.robot_section
    for name, command in _robot_commands(opts, py, section).items():
        on = robot.controller_host or robot.host if name == "controller" else robot.host
        client = ["--connect", endpoint[on], "--session-mode", "client"]
        commands[name] = opts.hosts[on].exec([*command, *client])
    return commands


def service_env() -> dict[str, str]:
    """The services' environment: this one, with ESB_PARENT_PID (they stop by themselves if this process is
    killed) and without an ESB_CONFIG of the caller's (their --config names the run's file)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1", **{PARENT_ENV: str(os.getpid())})
    env.pop(CONFIG_ENV, None)
    return env


def secure_env(opts: UpOptions, name: str) -> dict[str, str]:
    """What --secure adds to `name`'s environment: its own credentials, client mode (none without it); in a
    fleet each robot's services have their own (esb_supervisor.secure.user_name)."""
    if opts.secure is None:
        return {}
    return secure.client_env(opts.secure, secure.user_name(name, opts.robot if opts.fleet else None))


def router_names(opts: UpOptions) -> list[str]:
    """The routers of a system of several hosts, router-<host> (each a user of its own with --secure); [] for one
    host (its one router, "router")."""
    return [] if opts.hosts is None else [secure.host_router(name) for name in opts.hosts.hosts]


def supervisor_session_config(opts: UpOptions) -> SessionConfig:
    """The session of `esb up` itself (liveliness, the scenario's requests, status/supervisor): with --secure
    a client with the supervisor's credentials."""
    config = SessionConfig.from_network(opts.system.network, lockstep=opts.lockstep)
    if opts.secure is not None:
        config.mode, config.config_file = "client", str(secure.config_path(opts.secure, "supervisor"))
    return config


def _open_supervisor_session(opts: UpOptions, services: list[ServiceProcess]) -> zenoh.Session:
    """A peer waits for its router; a client (--secure, --lockstep) fails while the router is not listening yet:
    retried until the router is up, died, or STARTUP_TIMEOUT_S passed."""
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    config = supervisor_session_config(opts)
    while True:
        try:
            return open_session(config)
        except zenoh.ZError:
            if config.mode != "client" or time.monotonic() > deadline:
                raise
            _check(services)  # the router died: its death report rather than a refused connection
            time.sleep(0.1)


@dataclass
class ServiceProcess:
    name: str
    command: list[str]
    popen: subprocess.Popen | None = None
    tail: collections.deque = field(default_factory=lambda: collections.deque(maxlen=TAIL_LINES))
    stopping: bool = False
    started_at: float = 0.0  # time.monotonic() of the last start
    own_env: dict[str, str] = field(default_factory=dict)  # over the common env: --secure's credentials
    label: str = ""  # the prefix of its output lines (a fleet: robot/service); "": its name

    def start(self, env: dict[str, str]) -> None:
        if self.popen is not None:  # a restart: what is left of the dead one's group goes first (a child of it)
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.popen.pid, signal.SIGKILL)
        self.started_at = time.monotonic()
        self.popen = subprocess.Popen(
            self.command,
            env={**env, **self.own_env},
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        threading.Thread(target=self._pump, name=f"out-{self.name}", daemon=True).start()

    def _pump(self) -> None:
        assert self.popen is not None and self.popen.stdout is not None
        for line in self.popen.stdout:
            self.tail.append(line.rstrip("\n"))
            print(f"[{self.label or self.name:<10}] {line}", end="", flush=True)

    def died(self) -> bool:
        return self.popen is not None and not self.stopping and self.popen.poll() is not None

    def returncode(self) -> int | None:
        return None if self.popen is None else self.popen.poll()

    def stop(self) -> None:
        """SIGINT, then SIGTERM, then SIGKILL to the whole process group, each with a timeout."""
        self.stopping = True
        if self.popen is None or self.popen.poll() is not None:
            return
        for sig, timeout in STOP_STEPS:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                return
            try:
                self.popen.wait(timeout)
                return
            except subprocess.TimeoutExpired:
                print(f"esb up: {self.name} still running {timeout:g} s after {sig.name}", file=sys.stderr)

    def death_report(self) -> str:
        assert self.popen is not None
        tail = "\n".join(f"  {line}" for line in self.tail) or "  (no output)"
        return f"{self.label or self.name} exited with code {self.popen.returncode}; its last output:\n{tail}"


class ServiceDiedError(Exception):
    def __init__(self, service: ServiceProcess) -> None:
        super().__init__(service.name)
        self.service = service


def _check(services: list[ServiceProcess]) -> None:
    for service in services:
        if service.died():
            raise ServiceDiedError(service)


def _wait_alive(session, opts: UpOptions, services: list[ServiceProcess], names: set[str]) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    missing = names
    while missing:
        _check(services)
        if time.monotonic() > deadline:
            raise CliError(f"not alive {STARTUP_TIMEOUT_S:g} s after start: {', '.join(sorted(missing))}")
        missing = client.wait_alive(session, opts.robot, names, timeout=0.5)
    who = f"{opts.robot}: " if opts.fleet else ""
    print(f"esb up: {who}alive: {', '.join(sorted(names))}", flush=True)


def _raise_interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def check_endpoint_free(endpoint: str) -> None:
    """Raise CliError if something already listens on the router's TCP endpoint. Otherwise our router would
    fail to start while every service of ours found the *other* system there and took it for its own: a
    second `esb up` would steer the first one's robot."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto != "tcp" or not port.isdigit():
        return  # only TCP is checked; other transports fail at the router's start
    with socket.socket(socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a closed run's TIME_WAIT is no conflict
        try:
            probe.bind((host.strip("[]"), int(port)))
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE:
                return  # not an address of this host, say: the router's own start reports it
            raise CliError(
                f"{endpoint} is in use ({exc.strerror}): another `esb up` or router runs there "
                "(`esb status` shows it). Stop it, or give this system its own router with "
                "--connect tcp/127.0.0.1:PORT"
            ) from None


def _say(line: str) -> None:
    print(f"esb up: {line}", flush=True)


class Restarts:
    """`esb up --on-failure restart`: the launcher's side of supervision.Supervisor (which decides when).

    A restarted recorder writes the next free run.N.mcap beside the first file; a restarted controller
    gets the scenario's tasks and the stack the scenario had applied; each restart is published as an
    esb.ServiceStatus on esb/<robot>/status/supervisor, which the recorder records."""

    def __init__(
        self,
        session,
        opts: UpOptions,
        sc: scenario.Scenario,
        env: dict[str, str],
        services: list[ServiceProcess],
        player: ScenarioPlayer,
    ) -> None:
        self.session, self.opts, self.sc, self.env, self.player = session, opts, sc, env, player
        self.through = 0.0  # the latest simulation time the player has seen: its stack changes up to there
        self.status = ServiceStatusPublisher(session, "supervisor", opts.robot)
        self._last = Status("running")  # repeated once a period
        # Tokens appearing (PUT) and going (DELETE), drained each pass: no waiting in the loop.
        self._prefix = topics.liveliness_key("", opts.robot)
        self._tokens = session.liveliness().declare_subscriber(f"{self._prefix}**", zenoh.handlers.FifoChannel(256))
        self._alive_again: set[str] = set()  # restarted services whose new token has appeared
        self._asked = 0.0  # time.monotonic() of the last liveliness query
        self.supervisor = supervision.Supervisor(
            services, self._restart, self._alive, self._back, _say, self._publish, startup_timeout_s=STARTUP_TIMEOUT_S
        )
        self._publish("running", f"supervising {', '.join(s.name for s in services)}", {})

    def check(self) -> None:
        """Restarts what died (raises supervision.GaveUpError when `esb up` must stop instead)."""
        if self.player.sim_time is not None:
            self.through = max(self.through, self.player.sim_time)
        while (sample := self._tokens.try_recv()) is not None:
            name = str(sample.key_expr).removeprefix(self._prefix)
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive_again.add(name)
            else:
                self._alive_again.discard(name)
        self.supervisor.check()
        self.status.maybe_publish(time.monotonic(), self._report)  # a periodic report, as every service has

    def controller_away(self) -> bool:
        """The controller is being restarted: the scenario waits (its stack changes would find nobody)."""
        return self.supervisor.away("controller")

    def close(self) -> None:
        self._tokens.undeclare()
        self.status.undeclare()

    def _publish(self, state: str, message: str, counters: dict[str, float]) -> None:
        self._last = Status(state, message, counters)
        self.status.publish(self._report())

    def _report(self) -> Status:
        last = self._last
        return Status(last.state, last.message, last.counters, stamp=self.player.sim_time or 0.0)

    def _restart(self, service: ServiceProcess) -> None:
        if service.name == "recorder" and "--log" in service.command and self.opts.log is not None:
            log = supervision.next_log_path(self.opts.log)
            service.command = supervision.with_log(service.command, log)
            _say(f"recorder: the log continues in {log} (the first part is {self.opts.log})")
        self._alive_again.discard(service.name)  # from here on only the new process's token counts
        self._asked = time.monotonic()  # and the first query only later, when the old token is surely gone
        service.start(self.env)

    def _alive(self, service: ServiceProcess) -> bool:
        if service.name in self._alive_again:
            return True
        if time.monotonic() - self._asked > 2.0:  # a token announcement missed (a router restart, say): ask
            self._asked = time.monotonic()
            if service.name in client.alive_services(self.session, self.opts.robot, timeout=0.3):
                self._alive_again.add(service.name)
                return True
        return False

    def _back(self, service: ServiceProcess) -> None:
        if service.name != "controller":
            return
        self.player.install_tasks()  # a new controller knows only its safety tasks
        stack = supervision.current_stack(self.sc.timeline, self.through, self.player.rejected)
        if stack is not None and stack != scenario.EMPTY_STACK:
            reply = client.request(self.session, topics.controller_request_key(self.opts.robot), "stack.set", stack)
            _say(f"controller: stack {stack!r} set again: " + ("applied" if reply.ok else f"REJECTED: {reply.error}"))
        if self.player.ahead:  # and the changes still to come, which the old controller had been holding
            self.player.schedule_timeline(after=self.through)


@dataclass
class RobotRun:
    """One robot of an `esb up`: its options, scenario, services, and once started its player and restarts."""

    opts: UpOptions
    sc: scenario.Scenario
    services: list[ServiceProcess] = field(default_factory=list)
    player: ScenarioPlayer | None = None
    restarts: Restarts | None = None
    done: bool = False  # its player reached the end

    def step(self) -> bool:
        """One pass of the supervision loop; True once its scenario has played to its end."""
        assert self.player is not None
        if self.restarts is None:
            if self.player.step():
                return True
            _check(self.services)
        else:
            self.restarts.check()
            if not self.restarts.controller_away() and self.player.step():
                return True
        return False

    def close(self) -> None:
        if self.restarts is not None:
            self.restarts.close()
        if self.player is not None:
            self.player.close()


def _emitter(opts: UpOptions) -> Callable[[str], None]:
    """The player's console lines: `esb up: ...`, in a fleet with the robot's name."""
    who = f"{opts.robot}: " if opts.fleet else ""
    return lambda line: print(f"esb up: {who}{line}", flush=True)


def check_router_listening(endpoint: str) -> None:
    """--join: CliError unless something accepts TCP connections on `endpoint` (the running router)."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto != "tcp" or not port.isdigit():
        return  # only TCP is checked; the session reports the rest
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=2.0):
            return
    except OSError as exc:
        raise CliError(
            f"--join {endpoint}: no router there ({exc.strerror or exc}): start the first system with `esb up`, "
            "or leave --join out to start a router"
        ) from None


def _refuse_running_robots(session: zenoh.Session, runs: list[RobotRun]) -> None:
    """--join must not disturb what runs: a robot name with services alive on the network is refused."""
    for run in runs:
        alive = client.alive_services(session, run.opts.robot, timeout=1.0)
        if alive:
            raise CliError(
                f"--join: robot {run.opts.robot!r} already runs on that network ({', '.join(sorted(alive))} alive); "
                "give this one another name (--robot NAME, robots[].name)"
            )


def up(opts: UpOptions, sc: scenario.Scenario, others: list[tuple[UpOptions, scenario.Scenario]] | None = None) -> int:
    """Run the system to its scenario's end: `opts`' robot, and in a fleet the `others` (each with its own
    services, player and restarts; the one router and the supervisor's session shared)."""
    runs = [RobotRun(opts, sc), *(RobotRun(o, s) for o, s in others or [])]
    if opts.join:
        check_router_listening(opts.router)
    elif opts.hosts is None:  # the hosts' namespaces are this run's own: nothing else listens there
        check_endpoint_free(opts.router)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # even when started with SIGINT ignored (a script's &)
    env = service_env()
    for run in runs:
        label = f"{run.opts.robot}/" if run.opts.fleet else ""
        run.services = [
            ServiceProcess(n, c, own_env=secure_env(run.opts, n), label=label + n if label else "")
            for n, c in service_commands(run.opts).items()
        ]
    services = [s for run in runs for s in run.services]  # every process, in start order
    for sig in (signal.SIGTERM, signal.SIGHUP):  # terminated, or its terminal closed: still stop the services
        signal.signal(sig, _raise_interrupt)
    died, gave_up = None, None
    try:
        routers = [s for s in services if secure.is_router(s.name)]  # several hosts: one each
        for router in routers:
            router.start(env)
        with _open_supervisor_session(opts, services) as session:
            if routers:
                _wait_alive(session, opts, services, {r.name for r in routers})
            else:
                _refuse_running_robots(session, runs)
            # The simulator starts last, once the controller holds the scenario's tasks and its whole timeline
            # (and so runs its loop): the controller answers from the simulator's first state on, and a lockstep
            # run is the same from cycle 0 on (the simulator's first state starts the clock).
            for run in runs:
                for service in run.services:
                    if service not in routers and service.name != "simulator":
                        service.start(env)
            for run in runs:
                _wait_alive(session, run.opts, services, {s.name for s in run.services if s.name != "simulator"})
                run.player = ScenarioPlayer(
                    session, run.opts.robot, run.sc, until=run.opts.until, emit=_emitter(run.opts), ahead=True
                )
                run.player.install_tasks()
                run.player.schedule_timeline()
            for run in runs:
                later = [s for s in run.services if s.name == "simulator"]
                for service in later:
                    service.start(env)
                if later:
                    _wait_alive(session, run.opts, services, {s.name for s in run.services})
            for run in runs:
                if run.opts.on_failure == "restart" and run.player is not None:  # a death from here on: restart
                    run.restarts = Restarts(session, run.opts, run.sc, env, run.services, run.player)
            while not all(run.done for run in runs):
                for run in runs:
                    if not run.done and run.step():
                        run.done = True
                        assert run.player is not None
                        who = f"{run.opts.robot}: " if run.opts.fleet else ""
                        print(
                            f"esb up: {who}reached t={run.player.sim_time:.3f} s (until {run.opts.until:g} s); "
                            "stopping",
                            flush=True,
                        )
                time.sleep(0.005)
            for run in runs:
                run.close()
    except ServiceDiedError as exc:
        died = exc.service
    except supervision.GaveUpError as exc:
        gave_up = exc
    except KeyboardInterrupt:
        print("esb up: interrupted; stopping", file=sys.stderr, flush=True)
    finally:
        # Reverse start order: the controller first (the simulator then holds), the recorder and router last.
        # A second Ctrl-C must not cut this short (the escalation to SIGKILL bounds how long it takes).
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        for service in reversed(services):
            service.stop()
        signal.signal(signal.SIGINT, previous)
    if gave_up is not None:
        print(gave_up.service.death_report(), file=sys.stderr)
        raise CliError(gave_up.reason)
    if died is not None:
        print(died.death_report(), file=sys.stderr)
        raise CliError(f"service {died.label or died.name} died (exit code {died.returncode()}); stopped the others")
    rejected = sum(len(run.player.rejected) for run in runs if run.player is not None)
    if rejected:
        raise CliError(f"{rejected} stack change(s) rejected by the controller (see above)")
    return 0


def register(parser: argparse.ArgumentParser) -> None:
    """`esb up`'s flags: each one overrides a field of the system file (-f, else the built-in default)."""
    parser.add_argument(
        "-f",
        "--file",
        metavar="FILE",
        help=f"system file to run (YAML or JSON, `esb config show`); default: ${CONFIG_ENV}, else the built-in "
        "default system",
    )
    parser.add_argument(
        "--lockstep",
        action="store_true",
        default=None,
        help="the simulator steps only when the controller has answered (deterministic) (run.lockstep)",
    )
    parser.add_argument(
        "--scenario",
        metavar="FILE",
        help="scenario to play (robots[0].scenario; default: the arm's own, for the iiwa7 the paper's experiment)",
    )
    parser.add_argument(
        "--model",
        metavar="NAME|PATH",
        help=f"the arm: {', '.join(model_names())} (`esb models`), or a .urdf / MJCF .xml file with --ee-frame "
        "(robots[0].model; default: the scenario's model, else iiwa7)",
    )
    parser.add_argument("--ee-frame", metavar="FRAME", help="the description's end-effector frame (robots[0].ee_frame)")
    parser.add_argument(
        "--camera-frame",
        metavar="FRAME",
        help="the frame the wrist camera is fixed to (robots[0].camera_frame; default: the arm's own, or the EE)",
    )
    parser.add_argument(
        "--until", type=float, metavar="S", help="stop at this simulation time (run.until; default: the scenario's end)"
    )
    log = parser.add_mutually_exclusive_group()
    log.add_argument("--log", type=Path, metavar="FILE.mcap", help="log file (default: logs/run-<time>.mcap)")
    log.add_argument("--no-log", action="store_true", help="do not start the recorder (recorder.enabled false)")
    parser.add_argument("--foxglove", action="store_true", help="serve the live data to Foxglove (recorder.foxglove)")
    parser.add_argument(
        "--camera-video",
        action="store_true",
        help="also record the camera as H.264 video (foxglove.CompressedVideo on camera/video, which Foxglove and "
        "Rerun play; needs PyAV) (recorder.camera_video)",
    )
    parser.add_argument(
        "--no-camera",
        action="store_true",
        help="no camera images and no vision: the look-at task follows the tag's true pose, which the "
        "simulator publishes on simulator/tag at the camera rate (faster, and not a test of vision) "
        "(robots[0].camera.enabled false)",
    )
    parser.add_argument(
        "--controller",
        choices=("esb", "hqp"),
        help="esb: the paper's controller, one QP (13) per stack; hqp: the strict-hierarchy baseline of "
        "`esb reproduce hqp`, same stacks and transitions (robots[0].controller.kind, default esb)",
    )
    parser.add_argument(
        "--mode",
        choices=MODES,
        help="velocity: the controller commands joint velocities, which the simulator tracks by the FRI-like "
        "law of eq. 55; torque: the controller solves the torque QP of Section V (torque bounds as integral "
        "CBFs) and the simulator applies its torques on top of gravity compensation (robots[0].mode, default "
        "velocity)",
    )
    parser.add_argument(
        "--rt-priority",
        type=realtime.priority_arg,
        metavar="N",
        help="SCHED_FIFO priority of the controller (the simulator gets N+1) in realtime runs; "
        f"0: normal scheduling (run.rt_priority; default {DEFAULT_RT_PRIORITY}; 0 with --lockstep, which "
        "needs no deadline)",
    )
    parser.add_argument(
        "--on-failure",
        choices=supervision.ON_FAILURE,
        help="a service that dies while the system runs: restart it (with a backoff of "
        "0.5 s doubling to 10 s; more than 5 restarts of one service within 120 s stop "
        "the system) or stop the whole system (run.on_failure; default: restart)",
    )
    parser.add_argument(
        "--secure",
        action="store_true",
        help="authenticate every service and enforce the access rules of the Docker deployment "
        "(fresh credentials per run in a private folder, removed at exit; the services "
        "are clients of the router) (network.secure)",
    )
    parser.add_argument(
        "--driver",
        choices=DRIVERS,
        help="the robot side: esb-stack's simulator, or franka: a Franka FR3 through libfranka (esb_franka; "
        "with --model fr3 and --robot-ip; docs/franka.md) (robots[0].driver; default simulator)",
    )
    parser.add_argument(
        "--robot-ip",
        metavar="IP",
        help="the FR3's address, for --driver franka (robots[0].franka.ip; franka-sim: 127.0.0.1)",
    )
    parser.add_argument(
        "--in-process",
        action="store_true",
        help="every service in this one process, stepped as in --lockstep: the same recording, bit for bit, for "
        "a fraction of the CPU time; no Zenoh, nothing to connect to while it runs (docs/in-process.md)",
    )
    parser.add_argument(
        "--join",
        metavar="ENDPOINT",
        help="join the network of a running `esb up` (its router at ENDPOINT) with this system's robots, starting "
        "no router of its own; a robot name already running there is refused (network.router)",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the command lines and exit")


def flag_overrides(args: argparse.Namespace, base: Robot) -> dict[str, object]:
    """The system file's fields the given flags set (dotted paths, esb_config.load.override). A new model
    or scenario resets what follows from it unless given too: --model the scenario (its own) and the robot's
    name (its key), --scenario the model (the one the scenario names)."""
    r = "robots.0."
    changes: dict[str, object] = {}
    pairs = (
        ("lockstep", "run.lockstep"),
        ("until", "run.until"),
        ("rt_priority", "run.rt_priority"),
        ("on_failure", "run.on_failure"),
        ("robot", r + "name"),
        ("model", r + "model"),
        ("ee_frame", r + "ee_frame"),
        ("camera_frame", r + "camera_frame"),
        ("scenario", r + "scenario"),
        ("mode", r + "mode"),
        ("controller", r + "controller.kind"),
        ("driver", r + "driver"),
        ("robot_ip", r + "franka.ip"),
    )
    for flag, path in pairs:
        if getattr(args, flag, None) is not None:
            changes[path] = getattr(args, flag)
    if getattr(args, "robot_ip", None) and changes.get(r + "driver", base.driver) != "franka":
        raise CliError("--robot-ip is for --driver franka (the simulator has no address)")
    if args.lockstep and args.rt_priority is None:
        changes["run.rt_priority"] = None  # lockstep needs no deadline: 0 (esb_config.resolve)
    played = None if args.scenario is None else arm_scenario(args.scenario, args.model or base.model)
    if played is not None:  # a shipped scenario's variant for the arm that runs (obstacle: obstacle_ur5)
        changes[r + "scenario"] = played
    if played is not None and args.model is None:
        try:
            named = scenario.load(played).model
        except scenario.ScenarioError as exc:
            raise CliError(str(exc)) from exc
        if named is not None and named != base.model:
            changes[r + "model"] = named
    if (r + "model") in changes and changes[r + "model"] != base.model:
        changes.setdefault(r + "scenario", None)
        if args.robot is None:
            changes[r + "name"] = None
    if args.no_camera:
        changes[r + "camera.enabled"] = False
        changes[r + "controller.tag_source"] = None  # the simulator's true pose (esb_config.resolve)
    if args.no_log:
        changes["recorder.enabled"] = False
    if args.log is not None:
        changes["recorder.log"], changes["recorder.enabled"] = args.log, True
    if args.foxglove:
        changes["recorder.foxglove"] = True
    if args.camera_video:
        changes["recorder.camera_video"] = True
    if args.secure:
        changes["network.secure"] = True
    connect = parse_endpoints(args.connect)
    if connect:
        changes["network.router"] = connect[0]
    if getattr(args, "join", None):
        changes["network.router"] = args.join
    return changes


ROBOT_FLAGS = (  # `esb up` flags that set one robot's field: robots[0]'s, hence not for a fleet
    "robot",
    "model",
    "ee_frame",
    "camera_frame",
    "scenario",
    "mode",
    "controller",
    "driver",
    "robot_ip",
)


def fleet_overrides(args: argparse.Namespace, system: System) -> dict[str, object]:
    """The fields the flags set in a system of several robots: the system-wide ones as for one robot, --no-camera
    for every robot; a flag of one robot's field is a CliError (the file sets it per robot)."""
    given = [f for f in ROBOT_FLAGS if getattr(args, f, None) is not None]
    if given:
        flag = "--" + given[0].replace("_", "-")
        names = ", ".join(str(r.name) for r in system.robots)
        raise CliError(
            f"{flag}: the system has {len(system.robots)} robots ({names}); set it per robot in the system file "
            "(robots[].*)"
        )
    no_camera = args.no_camera
    args.no_camera = False
    try:
        changes = flag_overrides(args, system.robots[0])
    finally:
        args.no_camera = no_camera
    if no_camera:
        for i in range(len(system.robots)):
            changes[f"robots.{i}.camera.enabled"] = False
            changes[f"robots.{i}.controller.tag_source"] = None
    return changes


def system_of(args: argparse.Namespace) -> System:
    """The resolved system `esb up` runs: the file (-f; default: $ESB_CONFIG, else the built-in default) with the
    flags' fields set; CliError with one line per problem."""
    if not args.file and os.environ.get(CONFIG_ENV):
        args.file = os.environ[CONFIG_ENV]  # as every service and `esb` command reads it
    try:
        system = load(args.file) if args.file else System()
        if len(system.robots) > 1:
            return resolve(override(system, fleet_overrides(args, system)))
        return resolve(override(system, flag_overrides(args, system.robots[0])))
    except SystemFileError as exc:
        if len(exc.problems) == 1:  # one line: the problem with its path
            raise CliError(str(exc)) from None
        raise CliError(f"{len(exc.problems)} problem(s) in the system:\n{exc}") from None


def choose_arm(robot: Robot, index: int = 0) -> tuple[Arm, scenario.Scenario, str]:
    """The arm and the scenario the robot (robots[index]) runs, and the model as the services are to be told it (a
    shipped name or an absolute path); CliError where they do not fit."""
    try:
        arm = load_arm(robot.model, robot.ee_frame, robot.camera_frame)
    except DescriptionError as exc:
        raise CliError(f"robots[{index}].model: {exc}") from None
    if robot.scenario is None:
        raise CliError(
            f"--model {robot.model}: a description file has no scenario of its own: give --scenario FILE "
            f"(robots[{index}].scenario)"
        )
    try:
        sc = scenario.load(robot.scenario)
    except scenario.ScenarioError as exc:
        raise CliError(str(exc)) from exc
    if sc.model is not None and sc.model != robot.model:
        raise CliError(
            f"scenario {sc.path.name} is written for the {sc.model} (its targets are in that arm's workspace), "
            f"not for --model {robot.model}: give a scenario for {robot.model} (`esb models` names each arm's own)"
        )
    problem = scenario.joint_count_problem(sc, arm.nv)
    if problem:
        raise CliError(f"{sc.path.name}: {problem}, but the {arm.name} has {arm.nv} joints")
    return arm, sc, robot.model if robot.model in SHIPPED else str(arm.description)


def options(system: System, run_folder: Path | None = None) -> UpOptions:
    """The run of a resolved system: its arm and scenario checked, the log's name chosen, each path made
    absolute for the services, and the run's system file placed beside the log (else in `run_folder`)."""
    robot = system.robots[0]
    _arm, sc, model = choose_arm(robot)
    rec = system.recorder
    log = (rec.log or Path("logs") / f"run-{time.strftime('%Y%m%d-%H%M%S')}.mcap") if rec.enabled else None
    until = sc.until if system.run.until is None else system.run.until
    changes: dict[str, object] = {
        "robots.0.model": model,
        "robots.0.scenario": str(sc.path.resolve()),
        "run.until": until,
        "recorder.log": None if log is None else log.resolve(),
    }
    for_services = override(system, changes)
    config = log.with_name(log.stem + ".system.json") if log is not None else (run_folder or Path(".")) / "system.json"
    return UpOptions(for_services, sc.path, log, config.resolve())


def fleet_options(system: System, run_folder: Path | None = None) -> list[UpOptions]:
    """The runs of a resolved system of several robots, one per robot: as options() for each, sharing one system
    file; each robot's recorder writes its own log, <log stem>.<robot>.mcap (the recorder records only its
    robot's keys, esb/<robot>/**); run.until is the latest of the robots' scenarios' ends unless given."""
    played = [choose_arm(robot, i)[1:] for i, robot in enumerate(system.robots)]
    rec = system.recorder
    base = (rec.log or Path("logs") / f"run-{time.strftime('%Y%m%d-%H%M%S')}.mcap") if rec.enabled else None
    until = max(sc.until for sc, _ in played) if system.run.until is None else system.run.until
    changes: dict[str, object] = {"run.until": until, "recorder.log": None}
    for i, (sc, model) in enumerate(played):
        changes[f"robots.{i}.model"] = model
        changes[f"robots.{i}.scenario"] = str(sc.path.resolve())
    for_services = override(system, changes)
    stem = None if base is None else base.name.removesuffix(".mcap")
    config = base.with_name(f"{stem}.system.json") if base is not None else (run_folder or Path(".")) / "system.json"
    return [
        UpOptions(
            for_services,
            sc.path,
            None if base is None else base.with_name(f"{stem}.{robot.name}.mcap").resolve(),
            config.resolve(),
            index=i,
        )
        for i, ((sc, _), robot) in enumerate(zip(played, system.robots, strict=True))
    ]


def run_up(args: argparse.Namespace) -> int:
    if args.in_process:
        args.lockstep = True  # stepped as in --lockstep: the same system, hence the same run.json and messages
    system = system_of(args)
    if len(system.robots) > 1 and args.in_process:
        raise CliError(f"--in-process runs one robot; the system has {len(system.robots)}")
    if getattr(args, "join", None) and system.network.secure:
        raise CliError("--join with --secure: the running router has its own credentials; start one secure esb up")
    hosts = None
    if len(system.hosts) > 1:
        if getattr(args, "join", None) or args.in_process:
            # --join: the hosts are the first esb up's namespaces; --in-process: one process is one host
            raise CliError("a system of several hosts runs without --join and --in-process")
        if not args.dry_run:
            require_root(system)
        hosts = Hosts(system)
        port = system.network.router.rpartition(":")[2]
        first = hosts[system.hosts[0].name]
        system = override(system, {"network.router": f"tcp/{first.address}:{port}", "network.mode": "client"})
    with contextlib.ExitStack() as stack:
        folder = (
            None
            if system.recorder.enabled
            else Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="esb-up-")))
        )
        runs = fleet_options(system, folder) if len(system.robots) > 1 else [options(system, folder)]
        if getattr(args, "join", None):
            runs = [dataclasses.replace(o, join=True) for o in runs]
        if hosts is None:
            return _run(args, runs)
        runs = [dataclasses.replace(o, hosts=hosts) for o in runs]
        if args.dry_run:
            return _run(args, runs)
        with hosts:
            for h in hosts.hosts.values():
                _say(
                    f"host {h.name}: network namespace {h.namespace}, address {h.address}, link {h.link} "
                    f"(`ip -n {h.namespace} link set {h.link} down` cuts it)"
                )
            return _run(args, runs)


def _run(args: argparse.Namespace, runs: list[UpOptions]) -> int:
    opts = runs[0]
    scenarios = [scenario.load(o.scenario) for o in runs]
    if args.dry_run:
        for o, sc in zip(runs, scenarios, strict=True):
            robot = o.robot_section
            print(
                f"system     {o.config} (robot {o.robot}, model {robot.model}, router {o.router}; "
                "`esb config show -f` it once written)"
            )
            if o.system.network.secure:
                print(
                    "--secure: ESB_ZENOH_CONFIG=<folder>/<service>/zenoh.json5 for each service, credentials at start"
                )
            for name, command in service_commands(o).items():
                print(f"{name:<10} {shlex.join(command)}")
            print(f"scenario   {sc.path} until {o.until:g} s")
        return 0
    for o in runs:
        if o.log is not None:
            o.log.parent.mkdir(parents=True, exist_ok=True)
    opts.config.parent.mkdir(parents=True, exist_ok=True)
    opts.config.write_text(to_json(opts.system))
    _say(f"the system: {opts.config}")
    for o in runs:
        if not o.camera:
            who = f"{o.robot}: " if o.fleet else ""
            print(
                f"esb up: {who}--no-camera: no camera images and no vision; the look-at task follows the tag's true "
                f"pose from the simulator ({topics.TRUE_TAG.key(o.robot)})",
                flush=True,
            )
    sc = scenarios[0]
    others = list(zip(runs[1:], scenarios[1:], strict=True))
    if args.in_process:
        from esb_inprocess.up import up as up_in_process  # the one place that composes the services' cycles

        return up_in_process(opts, sc)
    if not opts.system.network.secure:
        return up(opts, sc, others)
    robots = [str(r.name) for r in opts.system.robots]
    hub = None if opts.hosts is None else secure.host_router(opts.system.hub())
    with secure.LocalCredentials(opts.router, robots, router_names(opts), hub) as credentials:
        supervisor = secure.client_env(credentials.folder, "supervisor")
        print(
            f"esb up: --secure: credentials in {credentials.folder} (removed at exit); `esb` commands from "
            "another terminal, as the supervisor:\n  export "
            + " ".join(f"{k}={shlex.quote(v)}" for k, v in {**supervisor, CONFIG_ENV: str(opts.config)}.items()),
            flush=True,
        )
        return up(
            dataclasses.replace(opts, secure=credentials.folder),
            sc,
            [(dataclasses.replace(o, secure=credentials.folder), s) for o, s in others],
        )
