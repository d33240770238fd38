"""`esb router`: a zenoh-python session in router mode (this stack has no zenohd binary).

Services are peers that connect to it; it does discovery (gossip), data flows peer to peer (in lockstep, and
with --secure, services are clients and data flows through it: esb_supervisor.launcher).
Like every service it declares a liveliness token and publishes esb.ServiceStatus twice a second.

Where services are its clients (hosts, --secure, lockstep) every cycle's state and command passes through it, so in
a real-time system it runs in SCHED_FIFO above the loops (run.rt_priority + ROUTER_PRIORITY_ABOVE, as the Docker
deployment's router): at normal scheduling, with two robots' simulators and controllers in SCHED_FIFO on two
cores, three routers between hosts waited for a free core and 40-80 % of the deadlines were missed.
"""

from __future__ import annotations

import dataclasses
import json
import time

import zenoh

from esb_config.models import System
from esb_runtime import realtime
from esb_runtime.commands import CliError, zenoh_reason
from esb_runtime.service import Service, Status
from esb_runtime.session import SessionConfig
from esb_supervisor.relay import Relay, tcp_address

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"
ROUTER_PRIORITY_ABOVE = 2  # above the simulator (run.rt_priority + 1) and the controller (run.rt_priority)


def router_config(listen: list[str] | None, connect: list[str] | None, system: System | None = None) -> SessionConfig:
    """Endpoints by flag, else the ESB_ZENOH_CONFIG file's, else DEFAULT_LISTEN; lossless in a lockstep system.

    A router does not connect to network.router: that is this router, where the services connect.
    """
    system = system or System()
    config = SessionConfig.from_network(
        system.network, lockstep=system.run.lockstep, mode="router", listen=listen or None, connect=connect or []
    )
    if not config.listen and not config.config_file:
        config.listen = [DEFAULT_LISTEN]
    if config.connect:  # another host's router: after a link or that router comes back, found within a second
        config.retry_max_ms = 1000
    return config


def _listen_endpoints(conf: zenoh.Config) -> str:
    endpoints = json.loads(conf.get_json("listen/endpoints"))
    if isinstance(endpoints, dict):  # per-mode form {router: [...], peer: [...]}
        endpoints = endpoints.get("router", [])
    return ", ".join(endpoints)


def router_priority(system: System, from_file: bool) -> int:
    """The router's SCHED_FIFO priority: ROUTER_PRIORITY_ABOVE the loops' in a real-time system read from a file
    (as the simulator and the controller take run.rt_priority only from one), else 0 (normal scheduling)."""
    loops = (system.run.rt_priority or 0) if from_file else 0
    return loops + ROUTER_PRIORITY_ABOVE if loops > 0 else 0


def delayed(config: SessionConfig, delay_ms: float) -> tuple[SessionConfig, list[Relay]]:
    """`config` with each endpoint it connects to reached through a Relay adding `delay_ms` each way (a host's
    hosts[].link_delay_ms), and those relays; unchanged with a delay of 0. CliError for a non-TCP endpoint."""
    if delay_ms <= 0 or not config.connect:
        return config, []
    try:
        targets = [tcp_address(e) for e in config.connect]
    except ValueError as exc:
        raise CliError(f"--link-delay-ms: {exc}") from exc
    relays = [Relay(target, delay_ms / 1e3) for target in targets]
    protocols = [e.partition("/")[0] for e in config.connect]
    return dataclasses.replace(config, connect=[r.endpoint(p) for r, p in zip(relays, protocols, strict=True)]), relays


def run_router(
    config: SessionConfig, robot: str, name: str = "router", rt_priority: int = 0, link_delay_ms: float = 0.0
) -> int:
    """Route until asked to stop (SIGINT, SIGTERM, a gone `esb up`); CliError when it cannot listen. `name` is
    its service name (liveliness token, status): a system of several hosts has a router-<host> on each.
    `rt_priority` > 0: SCHED_FIFO for its threads, unless it was started in SCHED_FIFO already (the Docker
    entrypoint's --fifo). `link_delay_ms` > 0: the routers it connects to are that far away (delayed())."""
    started = time.monotonic()
    config, relays = delayed(config, link_delay_ms)
    endpoints = _listen_endpoints(config.to_zenoh())
    try:
        service = Service(name, robot, config)
    except zenoh.ZError as exc:
        raise CliError(
            f"cannot start the router on {endpoints}: {zenoh_reason(exc)} "
            f"(is another router running? pick another endpoint with --listen)"
        ) from exc
    with service:
        if rt_priority > 0 and realtime.current_priority() == 0:  # its Zenoh threads run now: raise them all
            realtime.enter_loop(name.replace("-", "_"), rt_priority)
        info = service.session.info
        far = f", {link_delay_ms:g} ms each way to {', '.join(r.target[0] for r in relays)}" if relays else ""
        print(f"esb router: listening on {endpoints} (robot {robot}{far}); Ctrl-C to stop", flush=True)
        while not service.stop.is_set():
            counters = {
                "peers": len(list(info.peers_zid())),
                "routers": len(list(info.routers_zid())),
                "uptime_s": round(time.monotonic() - started, 1),
                "dropped_messages": 0,
            }
            service.status.publish(Status("running", f"listening on {endpoints}", counters))
            service.stop.wait(service.status.period_s)
    for relay in relays:
        relay.close()
    print("esb router: stopped", flush=True)
    return 0
