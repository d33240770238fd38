"""`esb router`: a zenoh-python session in router mode (this stack has no zenohd binary).

Services are peers that connect to it; it does discovery (gossip), data flows peer to peer (in lockstep, and
with --secure, services are clients and data flows through it: esb_supervisor.launcher).
Like every service it declares a liveliness token and publishes esb.ServiceStatus twice a second.
"""

from __future__ import annotations

import json
import time

import zenoh

from esb_config.models import System
from esb_runtime.commands import CliError, zenoh_reason
from esb_runtime.service import Service, Status
from esb_runtime.session import SessionConfig

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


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


def run_router(config: SessionConfig, robot: str, name: str = "router") -> int:
    """Route until asked to stop (SIGINT, SIGTERM, a gone `esb up`); CliError when it cannot listen. `name` is
    its service name (liveliness token, status): a system of several hosts has a router-<host> on each."""
    started = time.monotonic()
    endpoints = _listen_endpoints(config.to_zenoh())
    try:
        service = Service(name, robot, config)
    except zenoh.ZError as exc:
        raise CliError(
            f"cannot start the router on {endpoints}: {zenoh_reason(exc)} "
            f"(is another router running? pick another endpoint with --listen)"
        ) from exc
    with service:
        info = service.session.info
        print(f"esb router: listening on {endpoints} (robot {robot}); Ctrl-C to stop", flush=True)
        while not service.stop.is_set():
            counters = {
                "peers": len(list(info.peers_zid())),
                "routers": len(list(info.routers_zid())),
                "uptime_s": round(time.monotonic() - started, 1),
                "dropped_messages": 0,
            }
            service.status.publish(Status("running", f"listening on {endpoints}", counters))
            service.stop.wait(service.status.period_s)
    print("esb router: stopped", flush=True)
    return 0
