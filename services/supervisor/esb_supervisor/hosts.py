"""Hosts on one machine: each host of the system file a Linux network namespace, joined by veth pairs to one
bridge (in a switch namespace of its own), so that each has an address of its own and a link that can go down.

`esb up` (as root) creates them for a system of more than one host and removes them at its stop. Host i (its
index in hosts[]) gets the address <subnet>.(i+1)/24 on its end of a veth pair, the root namespace <subnet>.254
on its own veth to the bridge (so `esb up` and the `esb` commands reach every host's router). The names carry a
prefix of this run (its process id) and the subnet follows from it: two runs never share a name. This kernel has
no tc netem: a link is either up or down (Host.set_link); delay needs a user-space relay (bench/fleet.py).
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass

from esb_config.models import System
from esb_runtime.commands import CliError


@dataclass(frozen=True)
class Host:
    """One host as a network namespace: its namespace, its address, and its end of the veth pair (the link)."""

    name: str
    namespace: str
    address: str  # IPv4, without the prefix length
    link: str  # its veth end inside the namespace
    peer: str  # the other end, on the bridge

    def exec(self, command: list[str]) -> list[str]:
        """`command` run inside this host's namespace."""
        return ["ip", "netns", "exec", self.namespace, *command]

    def set_link(self, up: bool) -> None:
        """Its link up or down (from inside its namespace, as a cable pulled at the host)."""
        _ip("-n", self.namespace, "link", "set", self.link, "up" if up else "down")


def require_root(system: System) -> None:
    """A one-line CliError unless this process may create network namespaces (root)."""
    if os.geteuid() != 0:
        names = ", ".join(h.name for h in system.hosts)
        raise CliError(
            f"the system has {len(system.hosts)} hosts ({names}): esb up runs each as a network namespace, which "
            "needs root (run it as root, or put every robot on one host)"
        )


def _ip(*args: str) -> None:
    result = subprocess.run(["ip", *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise CliError(f"ip {' '.join(args)}: {result.stderr.strip() or 'failed'}")


class Hosts:
    """The namespaces of a system's hosts, created by create() and removed by remove() (a context manager)."""

    def __init__(self, system: System, tag: int | None = None) -> None:
        tag = os.getpid() if tag is None else tag
        self.prefix = f"e{tag % 100000}"
        self.subnet = f"10.77.{tag % 250}"
        self.bridge = f"{self.prefix}br"  # in the switch namespace
        self.switch = f"{self.prefix}-switch"
        self.root_link = f"{self.prefix}-root"  # the root namespace's end, <subnet>.254
        self.hosts = {
            h.name: Host(
                h.name,
                f"{self.prefix}-{h.name}",
                f"{self.subnet}.{i + 1}",
                f"{self.prefix}-{i}h",
                f"{self.prefix}-{i}r",
            )
            for i, h in enumerate(system.hosts)
        }
        self._made: list[str] = []  # what create() made, for remove()

    def __getitem__(self, name: str) -> Host:
        return self.hosts[name]

    def create(self) -> None:
        """The bridge, each host's namespace and veth pair, addresses, links up; CliError (and what was made
        removed) on a failure."""
        try:
            # The bridge in a namespace of its own (a switch): in the root namespace bridged frames met the
            # machine's firewall (br_netfilter: iptables' FORWARD chain, whose policy is DROP where Docker runs,
            # seen here); a new namespace has no rules. The root namespace joins the switch by one more veth.
            _ip("netns", "add", self.switch)
            self._made.append(f"netns:{self.switch}")
            sw = ("-n", self.switch)
            _ip(*sw, "link", "add", self.bridge, "type", "bridge")
            _ip(*sw, "link", "set", self.bridge, "up")
            to_switch = f"{self.prefix}-sw"
            _ip("link", "add", self.root_link, "type", "veth", "peer", "name", to_switch, "netns", self.switch)
            self._made.append(f"link:{self.root_link}")
            _ip(*sw, "link", "set", to_switch, "master", self.bridge, "up")
            _ip("addr", "add", f"{self.subnet}.254/24", "dev", self.root_link)
            _ip("link", "set", self.root_link, "up")
            for host in self.hosts.values():
                _ip("netns", "add", host.namespace)
                self._made.append(f"netns:{host.namespace}")
                _ip("-n", host.namespace, "link", "add", host.link, "type", "veth", "peer", "name", host.peer,
                    "netns", self.switch)  # fmt: skip
                _ip(*sw, "link", "set", host.peer, "master", self.bridge, "up")
                _ip("-n", host.namespace, "addr", "add", f"{host.address}/24", "dev", host.link)
                _ip("-n", host.namespace, "link", "set", host.link, "up")
                _ip("-n", host.namespace, "link", "set", "lo", "up")
        except CliError:
            self.remove()
            raise

    def remove(self) -> None:
        """Everything create() made, newest first (a namespace takes its veth pair with it)."""
        for item in reversed(self._made):
            kind, _, name = item.partition(":")
            args = ["netns", "del", name] if kind == "netns" else ["link", "del", name]
            subprocess.run(["ip", *args], capture_output=True)
        self._made.clear()

    def __enter__(self) -> Hosts:
        self.create()
        return self

    def __exit__(self, *_: object) -> None:
        self.remove()
