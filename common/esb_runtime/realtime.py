"""Real-time scheduling for the 3 ms loops (simulator, controller): SCHED_FIFO, locked memory, a quiet GC.

On a stock (non-PREEMPT_RT) Linux kernel the loops share two cores with the camera renderer, the
vision detector, the recorder and the router; under the default scheduler a camera frame or a
detector pass, each longer than a cycle, delays a state or a command by as long. SCHED_FIFO
threads preempt those at once. Every thread of the process is raised (Zenoh's runtime threads run
the subscriber callbacks and the socket I/O, so raising only the loop thread does not help), and
threads created later inherit the policy. Processes started afterwards must call ``best_effort()``
themselves (the camera process does), or they inherit it too.

Needs CAP_SYS_NICE (root, or the capability given to the service's user: docker/entrypoint.py does
that in a container) or an rtprio ulimit, and, on a kernel with RT group scheduling (cgroup v1), a
cpu cgroup with a real-time budget (cpu.rt_runtime_us > 0; Docker's own cgroup has none, hence
docker-compose.rt.yml). Without them nothing changes and the reason is returned (``refusal_reason``
names which one is missing), so the caller can say so and run on. The kernel's RT throttling
(sched_rt_runtime_us, 95 % by default, or the cgroup's budget) keeps a runaway loop from locking the machine.
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import gc
import os
from dataclasses import dataclass
from pathlib import Path

MCL_CURRENT = 1
CPU_DMA_LATENCY = "/dev/cpu_dma_latency"
_latency_fd: int | None = None  # held open for the life of the process: closing it lifts the request
MAX_PRIORITY = 98  # 99 is left to the kernel's own watchdog threads


@dataclass(frozen=True)
class RealtimeResult:
    """What make_realtime() could apply to this process, and what not (problems)."""

    priority: int  # SCHED_FIFO priority applied; 0: not real-time
    threads: int  # threads raised
    memory_locked: bool
    no_deep_idle: bool  # cpu_dma_latency held at 0
    problems: tuple[str, ...] = ()

    def describe(self) -> str:
        """One line for the start-up message: the policy, threads, memory and idle state, and any problems."""
        if self.priority == 0:
            text = "normal scheduling"
        else:
            text = (
                f"SCHED_FIFO {self.priority} on {self.threads} thread(s), memory "
                f"{'locked' if self.memory_locked else 'not locked'}, CPUs "
                f"{'kept out of deep idle' if self.no_deep_idle else 'may idle deeply'}"
            )
        return f"{text} ({'; '.join(self.problems)})" if self.problems else text


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def _lock_memory() -> str:
    """mlockall of what is mapped now (code, libraries, the start-up heap): nothing of it can be paged out.
    Not MCL_FUTURE: that populates every later mapping when it is made, and Python maps arenas as it goes;
    the first control cycle after it was many times slower, populating them. Failing this is not fatal."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError as exc:
        return f"mlockall unavailable: {exc}"
    if libc.mlockall(MCL_CURRENT) != 0:
        return f"mlockall failed: {os.strerror(ctypes.get_errno())} (raise the memlock ulimit)"
    return ""


def _hold_cpu_dma_latency() -> str:
    """PM QoS request of zero wake-up latency: idle CPUs poll instead of halting (what cyclictest does).
    On this project's KVM guests a halted vCPU made the next control cycle markedly slower (it must wake first)."""
    global _latency_fd
    if _latency_fd is not None:
        return ""
    try:
        fd = os.open(CPU_DMA_LATENCY, os.O_WRONLY)
    except OSError as exc:
        return f"{CPU_DMA_LATENCY}: {exc.strerror}"
    os.write(fd, (0).to_bytes(4, "little", signed=True))
    _latency_fd = fd
    return ""


def quiet_gc() -> None:
    """Move everything built at start-up out of the collector's view and collect less often: a full
    collection of the start-up heap (pinocchio, MuJoCo, protobuf) is long enough to miss a 3 ms deadline."""
    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 50, 1000)


def make_realtime(priority: int, lock_memory: bool = True) -> RealtimeResult:
    """SCHED_FIFO at `priority` (1..98) for every thread of this process, locked memory and no deep CPU
    idle; 0 leaves everything alone. What cannot be applied is listed in the result, never raised."""
    if priority <= 0:
        return RealtimeResult(0, 0, False, False)
    if priority > MAX_PRIORITY:
        raise ValueError(f"real-time priority {priority}: use 1..{MAX_PRIORITY} (0 turns it off)")
    if not hasattr(os, "sched_setscheduler"):
        return RealtimeResult(0, 0, False, False, ("this platform has no SCHED_FIFO",))
    param = os.sched_param(priority)
    raised = 0
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            raised += 1
        except PermissionError:
            return RealtimeResult(0, 0, False, False, (f"SCHED_FIFO not permitted: {refusal_reason()}",))
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
    problems = [p for p in (_lock_memory() if lock_memory else "", _hold_cpu_dma_latency()) if p]
    locked = lock_memory and not any(p.startswith("mlockall") for p in problems)
    return RealtimeResult(priority, raised, locked, _latency_fd is not None, tuple(problems))


CAP_SYS_NICE = 23  # bit of CAP_SYS_NICE in /proc/<pid>/status Cap* masks (linux/capability.h)


def _has_cap_sys_nice() -> bool:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("CapEff:"):
                return bool(int(line.split()[1], 16) >> CAP_SYS_NICE & 1)
    except OSError:
        pass
    return os.geteuid() == 0


def rt_group_scheduling() -> bool:
    """Whether this host has cgroup v1 with RT group scheduling (its cpu controller's root has cpu.rt_runtime_us):
    a child cgroup then has no real-time budget unless given one, Docker's included, so the containers need
    docker-compose.rt.yml for SCHED_FIFO. Docker's own cgroup (cpu/docker) appears only with its first
    container: on a machine where none has run since boot it is not there yet, and the host is no different."""
    return Path("/sys/fs/cgroup/cpu/cpu.rt_runtime_us").exists()


def _cgroup_rt_runtime_us() -> int | None:
    """cpu.rt_runtime_us of this process's cpu cgroup (cgroup v1 with RT group scheduling), else None.
    Inside a container the cgroup is mounted as the root of /sys/fs/cgroup/cpu; on a host, at its path."""
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        _, controllers, path = line.split(":", 2)
        if "cpu" in controllers.split(","):
            for candidate in (f"/sys/fs/cgroup/cpu{path}", "/sys/fs/cgroup/cpu"):
                try:
                    return int(Path(candidate, "cpu.rt_runtime_us").read_text())
                except (OSError, ValueError):
                    continue
    return None


def refusal_reason() -> str:
    """Why this process may not use SCHED_FIFO, as a hint the user can act on."""
    if not _has_cap_sys_nice():
        try:
            import resource

            rtprio = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
        except (ImportError, OSError, AttributeError):
            rtprio = 0
        if rtprio == 0:
            return (
                "no CAP_SYS_NICE and an rtprio ulimit of 0: run as root, grant CAP_SYS_NICE or raise the "
                "rtprio ulimit (docker: docker/entrypoint.py gives it to the 3 ms services)"
            )
    if _cgroup_rt_runtime_us() == 0:
        return (
            "this process's cpu cgroup has no real-time budget (cpu.rt_runtime_us = 0: RT group scheduling, "
            "cgroup v1); in Docker use the override: docker compose -f docker-compose.yml "
            "-f docker-compose.rt.yml up"
        )
    return "refused by the kernel (check the rtprio ulimit and the cgroup's cpu.rt_runtime_us)"


def current_priority() -> int:
    """SCHED_FIFO/SCHED_RR priority of the calling thread; 0 under normal scheduling."""
    if not hasattr(os, "sched_getscheduler"):
        return 0
    try:
        if os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR):
            return os.sched_getparam(0).sched_priority
    except OSError:
        pass
    return 0


def enter_loop(service: str, priority: int) -> RealtimeResult:
    """What a 3 ms service does once started, right before its loop: quiet the GC, raise its threads, say so."""
    quiet_gc()
    result = make_realtime(priority)
    print(f"esb_{service}: {result.describe()}", flush=True)
    return result


def best_effort(nice: int = 0) -> None:
    """Normal scheduling for every thread of this process (undoes an inherited SCHED_FIFO), then `nice`."""
    if hasattr(os, "sched_setscheduler"):
        for tid in _threads():
            try:
                if os.sched_getscheduler(tid) != os.SCHED_OTHER:
                    os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except (PermissionError, ProcessLookupError):
                continue
    if nice:
        os.nice(nice)


def priority_arg(text: str) -> int:
    """argparse type of --rt-priority."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= MAX_PRIORITY:
        raise argparse.ArgumentTypeError(f"{value}: use 1..{MAX_PRIORITY}, or 0 for normal scheduling")
    return value


def add_priority_flag(parser: argparse.ArgumentParser, default: int = 0) -> None:
    """--rt-priority N (default: `default`, the system file's run.rt_priority under `esb up`, else 0): the one
    definition the 3 ms services share."""
    parser.add_argument(
        "--rt-priority",
        type=priority_arg,
        default=default,
        metavar="N",
        help=f"SCHED_FIFO priority 1..{MAX_PRIORITY} of the 3 ms loop, locked memory, "
        "no deep CPU idle; 0: normal scheduling (default %(default)s)",
    )
