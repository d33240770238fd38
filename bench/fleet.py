"""A fleet on one machine: two robots of different arms on three hosts (network namespaces, as root), their
isolation, a partition, a router's restart, distance through a user-space relay, and how the cost adds up
from 1 to 4 robots. Writes results/fleet.json.

    sudo .venv/bin/python bench/fleet.py [--quick]

Every robot runs with --no-camera (the tag's true pose from the simulator): one robot with its camera takes
about 1.3 cores of this 2-core machine. Figures taken while other work runs on the machine are loaded figures.

- robots / partition / router_restart: one real-time run of `esb up` on hosts ops, cell, brain: the left robot
  (iiwa7) on cell with its controller on brain, the right robot (panda) wholly on cell. After a settling time
  brain's link goes down for PARTITION_S, then up; later the router on brain is killed (esb up restarts it).
  missed_deadlines_percent: outside the two faults (the cut to its recovery, the kill to its recovery) and the
  stop; missed_deadlines_percent_with_faults: the whole run. hold_ms: on the robot's clock, from the last state a
  command answered to the left robot's first holding state (3 ms per cycle); hold_after_cut_ms: from just
  before `ip link set down` to that state's arrival at the recorder (wall time); recovery_s: from the link up to
  its first state running again; other_robots_holds: the right robot's holds from the cut to the recovery.
- isolation: esb_supervisor.isolation, the right robot's credentials trying every key of the left robot.
- relay: the round trip of a Zenoh put answered by an echo, each crossing a TCP relay that delays every chunk
  by added_ms in each direction (this kernel has no tc netem). holds: not measured through the full system yet.
- scaling: 1..4 robots (iiwa7, panda, ur5, xarm7) on one host, lockstep and real time: missed deadlines (of
  all robots' states; real time only) and the CPU time of esb up and its services over the wall time [% of one
  core]; wall_s is the whole `esb up`, start-up included.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import zenoh  # noqa: E402
from fleet_support import Up, link, robot_holds, three_hosts_system  # type: ignore[import-not-found]  # noqa: E402  (tests/, above)

from esb_runtime.commands import CliError  # noqa: E402
from esb_supervisor import isolation, secure  # noqa: E402
from esb_supervisor.relay import Relay  # noqa: E402
from esb_tools.logs.cycles import StateSample, cycle_stats  # noqa: E402
from esb_tools.logs.info import state_sample, summarize  # noqa: E402
from esb_tools.logs.read import LogFile  # noqa: E402

PARTITION_S = 1.5
RELAY_MS = (0, 1, 5, 20)  # added to brain's link, each way [ms]
MODELS = ("iiwa7", "panda", "ur5", "xarm7")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _samples(log: Path, robot: str) -> tuple[list[StateSample], dict[int, int]]:
    """The robot's states (t: log time [s] since the epoch, so that the faults' windows compare) and the
    answers (state seq -> publish time of its first command), as esb log info reads them."""
    states: list[StateSample] = []
    answers: dict[int, int] = {}
    keys = [f"esb/{robot}/joint_state", f"esb/{robot}/joint_command"]
    with LogFile(log) as f:
        for m in f.messages(keys):
            d = m.decoded
            if d is None:
                continue
            if m.topic == keys[0]:
                states.append(state_sample(m.log_time / 1e9, d, m.publish_time))
            else:
                answers.setdefault(d.state_seq, m.publish_time)
    return states, answers


def _missed_outside(samples: tuple[list[StateSample], dict[int, int]], windows: list[tuple[int, int]]) -> float | None:
    """Missed 3 ms deadlines [%] (esb_tools.logs.cycles.cycle_stats: up to the last answered state) of the states
    received outside `windows` ([ns, ns] of log time: the faults the bench causes)."""
    states, answers = samples
    outside = [s for s in states if not any(a <= s.t * 1e9 <= b for a, b in windows)]
    stats = cycle_stats(outside, answers)
    return None if stats is None else round(stats.missed_deadlines_percent, 3)


def _hold_cycles(states: list[StateSample], since: int) -> int | None:
    """On the robot's clock: the cycles from the last state a command answered before the first hold after
    `since` [ns log time] to that holding state (the watchdog's 5 cycles and the one that saw it)."""
    states = sorted(states, key=lambda s: s.seq)
    first = next((s for s in states if s.t * 1e9 >= since and s.holding), None)
    if first is None:
        return None
    answered = [s.command_state_seq for s in states if s.seq < first.seq and s.command_state_seq]
    return first.seq - max(answered) if answered else None


def _held_since(states: list[tuple[int, bool]], since: int, until: int) -> bool:
    """Whether the robot held at some state in [since, until): a state running after it is a recovery."""
    return any(h for t, h in states if since <= t < until)


def _children(pid: int) -> list[int]:
    """Every descendant of `pid` (from /proc)."""
    parents: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _router_pid(up_pid: int, name: str) -> int | None:
    for pid in _children(up_pid):
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if name.encode() in cmdline and b"router" in cmdline:
            return pid
    return None


def hosts_run(folder: Path, settle_s: float, until: float) -> dict:
    """The real-time run on three hosts with a partition and a router restart (module docstring)."""
    system = folder / "hosts.yaml"
    system.write_text(three_hosts_system(free_port()))
    log = folder / "run.mcap"
    up = Up("-f", str(system), "--no-camera", "--until", str(until), "--log", str(log), cwd=folder)
    try:
        brain = up.wait_for(r"host brain: network namespace (\S+), address \S+, link (\S+)", 30)
        up.wait_for(r"right: alive: controller, recorder, simulator", 240)
        time.sleep(settle_s)
        down = link(brain.group(1), brain.group(2), up=False)
        time.sleep(PARTITION_S)
        back = link(brain.group(1), brain.group(2), up=True)
        time.sleep(4.0)
        pid = _router_pid(up.proc.pid, "router-brain")
        killed = time.time_ns()
        if pid is not None:
            os.kill(pid, signal.SIGKILL)
        back_match = None
        with contextlib.suppress(AssertionError):  # not back within a minute: recorded as None
            back_match = up.wait_for(r"router-brain is back, ([0-9.]+) s after it died", 60)
        code = up.wait(until + 300)
    finally:
        up.stop()
    samples = {name: _samples(folder / f"run.{name}.mcap", name) for name in ("left", "right")}
    left_states = [(round(s.t * 1e9), s.holding) for s in sorted(samples["left"][0], key=lambda s: s.t)]
    right = robot_holds(folder / "run.right.mcap")
    first_hold = next((t for t, h in left_states if t >= down and h), None)
    resumed = next((t for t, h in left_states if t >= back and not h), None)
    # Recovered: the left robot (its controller a client of router-brain) runs again once the router is back.
    after_kill = next(
        (t for t, h in left_states if t >= killed and not h and _held_since(left_states, killed, t)), None
    )
    recovery_end = resumed or back
    hold_cycles = _hold_cycles(samples["left"][0], down)
    # the faults this run causes, on the left robot: the partition and the router's restart, each to its recovery
    faults = [(down, recovery_end), (killed, after_kill or killed + 60_000_000_000)]
    robots = []
    for name, model, host in (("left", "iiwa7", "cell"), ("right", "panda", "cell")):
        h = robot_holds(folder / f"run.{name}.mcap")
        robots.append(
            {
                "name": name,
                "model": model,
                "host": host,
                "controller_host": "brain" if name == "left" else host,
                # outside the faults (the target's figure), and over the whole run with them
                "missed_deadlines_percent": _missed_outside(samples[name], faults),
                "missed_deadlines_percent_with_faults": h.missed_deadlines_percent,
                "holds": len(h.holds),
                "round_trip_p50_us": h.round_trip_p50_us,
                "round_trip_p99_us": h.round_trip_p99_us,
            }
        )
    return {
        "exit_code": code,
        "hosts": ["ops", "cell", "brain"],
        "robots": robots,
        "partition": {
            "robot": "left",
            "link_down_s": PARTITION_S,
            # the watchdog's figure, on the robot's clock: the last answered state to the first holding one
            "hold_ms": None if hold_cycles is None else 3 * hold_cycles,
            "hold_after_cut_ms": None if first_hold is None else round((first_hold - down) / 1e6, 1),
            "other_robots_holds": sum(1 for s, _ in right.holds if down <= s <= recovery_end),
            "other_robots_longest_hold_ms": max(
                (round(d * 1e3, 1) for s, d in right.holds if down <= s <= recovery_end and d is not None), default=0
            ),
            "recovered": resumed is not None,
            "recovery_s": None if resumed is None else round((resumed - back) / 1e9, 3),
        },
        "router_restart": {
            "router": "router-brain",
            "killed": pid is not None,
            "back_after_s": None if back_match is None else float(back_match.group(1)),
            "recovered": after_kill is not None,
            "recovery_s": None if after_kill is None else round((after_kill - killed) / 1e9, 3),
        },
    }


def isolation_check(folder: Path) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    secure.generate(folder, listen=endpoint, config_dir=None, robots=("left", "right"))
    with zenoh.open(isolation.router_config(folder, endpoint)):
        result = isolation.check(folder, endpoint, victim="left", attacker="right")
    return {
        **result.as_json(),
        "rightful_attempts": result.rightful_attempts,
        "rightful_obeyed": result.rightful_obeyed,
    }


def relay_round_trips(added_ms: float, n: int = 200) -> dict:
    """Round trips [us] of a put on ping answered on pong by an echo session, both clients of a router, the
    pinger's connection through a Relay (esb_supervisor.relay) adding added_ms each way: ping_p50_us, ..."""
    port = free_port()
    router_conf = zenoh.Config()
    router_conf.insert_json5("mode", '"router"')
    router_conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    router_conf.insert_json5("scouting/multicast/enabled", "false")

    def client(endpoint: str) -> zenoh.Session:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        return zenoh.open(conf)

    relay = Relay(("127.0.0.1", port), added_ms / 1e3)
    got = threading.Event()
    with zenoh.open(router_conf), client(f"tcp/127.0.0.1:{port}") as echo:
        echo.declare_subscriber("bench/ping", lambda s: echo.put("bench/pong", s.payload.to_bytes()))
        with client(f"tcp/127.0.0.1:{relay.port}") as pinger:
            pinger.declare_subscriber("bench/pong", lambda _s: got.set())
            time.sleep(1.0 + 4 * added_ms / 1e3)
            trips = []
            for i in range(n):
                got.clear()
                start = time.perf_counter_ns()
                pinger.put("bench/ping", str(i))
                if got.wait(2.0):
                    trips.append((time.perf_counter_ns() - start) / 1e3)
                time.sleep(0.003)
    relay.close()
    return {
        "added_ms": added_ms,
        "ping_p50_us": round(statistics.median(trips), 1) if trips else None,
        "ping_p99_us": round(sorted(trips)[int(0.99 * (len(trips) - 1))], 1) if trips else None,
        "ping_answered": len(trips),
        "ping_sent": n,
    }


def relay_run(folder: Path, added_ms: float, until: float) -> dict:
    """The hosts system with brain's link delayed by added_ms each way (hosts[].link_delay_ms: a relay in
    router-brain), no faults: what the left robot, whose controller is on brain, does; and the right robot."""
    delayed = three_hosts_system(free_port()).replace(
        "  - name: brain\n", f"  - name: brain\n    link_delay_ms: {added_ms:g}\n"
    )
    system = folder / f"relay{added_ms:g}.yaml"
    system.write_text(delayed)
    log = folder / f"relay{added_ms:g}.mcap"
    up = Up("-f", str(system), "--no-camera", "--until", str(until), "--log", str(log), cwd=folder)
    code = up.wait(until + 300)
    row: dict = {"added_ms": added_ms, "exit_code": code}
    for name in ("left", "right"):
        path = log.with_name(f"{log.stem}.{name}.mcap")
        with LogFile(path) as recorded:
            c = summarize(recorded).cycles
        states, answers = _samples(path, name)
        last = max(answers, default=0)
        run = [s for s in states if s.seq <= last] or states
        key = "" if name == "left" else "right_"
        row.update(
            {
                f"{key}round_trip_p50_us": None if c is None or c.robot_round_trip_median_ms is None
                else round(c.robot_round_trip_median_ms * 1e3, 1),
                f"{key}round_trip_p99_us": None if c is None or c.robot_round_trip_p99_ms is None
                else round(c.robot_round_trip_p99_ms * 1e3, 1),
                f"{key}holds": None if c is None else len(c.holds),
                f"{key}holding_percent": round(100 * sum(s.holding for s in run) / len(run), 1) if run else None,
                f"{key}missed_deadlines_percent": None if c is None else round(c.missed_deadlines_percent, 3),
            }
        )  # fmt: skip
        if name == "left":
            row["first_hold_reason"] = c.holds[0].reason if c is not None and c.holds else None
    # One 3 ms cycle cannot wait for a round trip above it: the robot runs late (within the watchdog's N cycles)
    # or holds (beyond them), and says why (the hold's reason).
    row["fits_3ms_cycle"] = row["round_trip_p99_us"] is not None and row["round_trip_p99_us"] < 3000
    return row


def scaling_run(folder: Path, robots: int, lockstep: bool, until: float) -> dict:
    system = folder / f"scale{robots}{'L' if lockstep else 'R'}.yaml"
    lines = ["robots:"] + [f"  - name: r{i}\n    model: {MODELS[i]}" for i in range(robots)]
    lines.append(f"network:\n  router: tcp/127.0.0.1:{free_port()}")
    system.write_text("\n".join(lines) + "\n")
    log = folder / f"scale{robots}{'L' if lockstep else 'R'}.mcap"
    mode = ["--lockstep"] if lockstep else []
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    result = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "up", "-f", str(system), "--no-camera", "--until", str(until),
         "--log", str(log), *mode],
        capture_output=True, text=True, cwd=folder, timeout=900,
    )  # fmt: skip
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    missed, states, unreadable = 0.0, 0, 0
    for i in range(robots):
        path = log if robots == 1 else log.with_name(f"{log.stem}.r{i}.mcap")  # one robot: the file itself
        if path.exists():
            try:
                h = robot_holds(path)
            except CliError:  # a recorder that did not finish its file (esb up gave up on a service)
                unreadable += 1
                continue
            missed += h.missed_deadlines_percent * h.states / 100
            states += h.states
    return {
        "robots": robots,
        "lockstep": lockstep,
        "exit_code": result.returncode,
        # Lockstep is not paced by the wall clock: no deadline to miss (its figure is the wall time).
        "missed_deadlines_percent": round(100 * missed / states, 3) if states and not lockstep else None,
        "cpu_percent": round(100 * cpu / wall, 1),
        "wall_s": round(wall, 1),
        "unreadable_logs": unreadable,
        "error": result.stderr.strip().splitlines()[-1] if result.returncode and result.stderr.strip() else None,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs (fewer figures)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "fleet.json")
    parser.add_argument("--skip", action="append", default=[], help="hosts, isolation, relay or scaling")
    parser.add_argument("--keep", type=Path, help="keep the runs' system files and logs in this folder")
    args = parser.parse_args()
    # --skip keeps the skipped parts' figures of an earlier run (the file's).
    out: dict = json.loads(args.out.read_text()) if args.out.exists() and args.skip else {}
    out.update({"camera": False, "note": "every robot --no-camera (the tag's true pose)"})
    out["load_average_1min_at_start"] = round(os.getloadavg()[0], 1)  # of this 2-core machine, other work included
    with tempfile.TemporaryDirectory(prefix="esb-fleet-") as tmp:
        folder = Path(tmp) if args.keep is None else args.keep
        folder.mkdir(parents=True, exist_ok=True)
        if "isolation" not in args.skip:
            (folder / "iso").mkdir(exist_ok=True)
            out["isolation"] = isolation_check(folder / "iso")
            print("isolation", out["isolation"], flush=True)
        if "hosts" not in args.skip:
            if os.geteuid() != 0:
                print("hosts: skipped (network namespaces need root)", file=sys.stderr)
            else:
                (folder / "hosts").mkdir(exist_ok=True)
                run = hosts_run(folder / "hosts", settle_s=3.0, until=30.0)
                out.update(run)
                print("hosts", json.dumps(run), flush=True)
        if "relay" not in args.skip:
            out["relay"] = []
            for ms in RELAY_MS:
                row = relay_round_trips(ms, n=100 if args.quick else 300)
                if os.geteuid() == 0:  # the full system on hosts (network namespaces)
                    (folder / "relay").mkdir(exist_ok=True)
                    row.update(relay_run(folder / "relay", ms, until=6.0 if args.quick else 15.0))
                out["relay"].append(row)
                print("relay", row, flush=True)
        if "scaling" not in args.skip:
            out["scaling"] = []
            for lockstep in (True, False):
                for n in range(1, 5):
                    row = scaling_run(folder, n, lockstep, until=2.0 if args.quick else 5.0)
                    row["load_average_1min"] = round(os.getloadavg()[0], 1)
                    out["scaling"].append(row)
                    print("scaling", row, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
