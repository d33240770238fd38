"""The 3 ms loop under `docker compose` against a local `esb up`, in one invocation (issue 14).

    python bench/compose_loop.py [--seconds 110] [--rt auto|on|off] [--image esb-stack:latest]
                                 [--out results/compose_loop.json] [--keep DIR]

1. compose: a project of its own (unique name, fresh credentials and logs folder in a temporary folder,
   as the docker tests do) plays the paper's experiment in real time (no lockstep); with --rt on (auto:
   when the host has RT group scheduling, /sys/fs/cgroup/cpu/docker/cpu.rt_runtime_us) the real-time
   override docker-compose.rt.yml is added. From the moment every service is alive it runs for --seconds
   of wall time, then `down` (the recorder finishes its file), and the recorder's log is read.
2. local: `esb up --until SECONDS --log FILE` (real time, its default SCHED_FIFO priorities) on its own
   router port, and its log is read the same way.
Both logs give: missed deadlines (no command within 3 ms of a state, in % of the states), watchdog holds,
and the robot's round trip (JointState.command_latency_us, state published -> its command applied) p50 and
p99, as `esb log info` computes them. Also the scheduling each compose service reported (ServiceStatus).
Needs the image (docker/build-offline-base.sh) and a Docker engine; run it on a quiet machine for figures
to compare (the results say what else was running: the load average).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

from bench_support import free_port, write_results

ROOT = Path(__file__).resolve().parent.parent
RT_CGROUP = Path("/sys/fs/cgroup/cpu/docker/cpu.rt_runtime_us")  # present: cgroup v1 with RT group scheduling
ALIVE_TIMEOUT_S = 240


def compose_command() -> list[str]:
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    return ["docker-compose"]


def figures(path: Path) -> dict:
    """The loop's figures from a recorded log (esb_supervisor.logs.info), and what each service reported."""
    from esb_runtime.service import SCHED_FIFO_COUNTER
    from esb_supervisor.logs.info import summarize
    from esb_supervisor.logs.read import LogFile

    with LogFile(path) as log:
        info = summarize(log)
        scheduling: dict[str, float] = {}
        for m in log.messages():
            if m.schema == "esb.ServiceStatus" and m.decoded is not None:
                scheduling[m.decoded.service] = m.decoded.counters.get(SCHED_FIFO_COUNTER, -1.0)
    c = info.cycles
    if c is None or c.states == 0:
        raise SystemExit(f"{path}: no joint states recorded")

    def us(ms: float | None) -> float | None:
        return None if ms is None else round(ms * 1e3, 1)

    return {
        "states": c.states,
        "missed_deadlines": c.missed_deadlines,
        "missed_deadlines_percent": round(100.0 * c.missed_deadlines / c.states, 3),
        "holds": len(c.holds),
        "round_trip_p50_us": us(c.robot_round_trip_median_ms),
        "round_trip_p99_us": us(c.robot_round_trip_p99_ms),
        "late_cycles": c.late_cycles,
        "period_p99_ms": round(c.period_p99_ms, 3),
        "log_duration_s": round(info.duration_s, 1),
        "log_file_mb": round(info.file_bytes / 1e6, 2),
        "log_payload_mb": round(sum(ch.payload_bytes for ch in info.channels) / 1e6, 2),
        "sched_fifo_priority": {k: int(v) for k, v in sorted(scheduling.items())},
    }


def run_compose(seconds: float, rt: bool, image: str, work: Path) -> dict:
    name = f"esbbench{uuid.uuid4().hex[:8]}"
    secrets, logs = work / "secrets", work / "logs"
    logs.mkdir()
    subprocess.run([sys.executable, str(ROOT / "docker" / "gen_credentials.py"), "--dir", str(secrets)], check=True)
    env = {
        **os.environ,
        "ESB_IMAGE": image,
        "ESB_SECRETS": str(secrets),
        "ESB_LOGS": str(logs),
        "ESB_FOXGLOVE_PUBLISH": "127.0.0.1:",
        "ESB_SCENARIO": "paper",
    }
    files = ["-f", str(ROOT / "docker-compose.yml")] + (["-f", str(ROOT / "docker-compose.rt.yml")] if rt else [])
    base = [*compose_command(), *files, "-p", name]
    try:
        subprocess.run([*base, "up", "-d"], env=env, check=True, capture_output=True, timeout=300)
        deadline = time.monotonic() + ALIVE_TIMEOUT_S
        while True:  # the supervisor starts playing once every service is alive (healthcheck.py --wait)
            out = subprocess.run([*base, "logs", "supervisor"], env=env, capture_output=True, text=True).stdout
            if "applied" in out:
                break
            if time.monotonic() > deadline:
                raise SystemExit(f"compose: the scenario did not start in {ALIVE_TIMEOUT_S} s:\n{out[-2000:]}")
            time.sleep(1)
        print(f"compose_loop: compose project {name} playing (rt override: {rt}); {seconds:g} s", flush=True)
        time.sleep(seconds)
    finally:
        subprocess.run([*base, "down", "-t", "30"], env=env, capture_output=True, timeout=300)
    (log,) = sorted(logs.glob("*.mcap"))
    return figures(log)


def run_local(seconds: float, work: Path) -> dict:
    log = work / "local.mcap"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cmd = [sys.executable, "-m", "esb_supervisor", "up", "--until", f"{seconds:g}", "--log", str(log)]
    print(f"compose_loop: local esb up for {seconds:g} s", flush=True)
    subprocess.run([*cmd, "--connect", endpoint], check=True, capture_output=True, timeout=seconds + 300)
    return figures(log)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=110.0, help="run length of each side [s] (default 110)")
    parser.add_argument("--rt", choices=("auto", "on", "off"), default="auto", help="add docker-compose.rt.yml")
    parser.add_argument("--image", default=os.environ.get("ESB_IMAGE", "esb-stack:latest"))
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "compose_loop.json")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="copy both logs here (compose.mcap, local.mcap)")
    args = parser.parse_args(argv)
    rt = args.rt == "on" or (args.rt == "auto" and RT_CGROUP.exists())
    with tempfile.TemporaryDirectory(prefix="compose_loop-") as tmp:
        work = Path(tmp)
        (work / "compose").mkdir()
        (work / "local").mkdir()
        load_before = os.getloadavg()
        compose = run_compose(args.seconds, rt, args.image, work / "compose")
        local = run_local(args.seconds, work / "local")
        load_after = os.getloadavg()
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            (compose_log,) = (work / "compose" / "logs").glob("*.mcap")
            shutil.copy(compose_log, args.keep / "compose.mcap")
            shutil.copy(work / "local" / "local.mcap", args.keep / "local.mcap")
    ratios = {
        k: (round(compose[k] / local[k], 2) if local[k] else None)
        for k in ("missed_deadlines_percent", "holds", "round_trip_p50_us", "round_trip_p99_us")
        if compose[k] is not None and local[k] is not None
    }
    result = {
        "seconds": args.seconds,
        "rt_override": rt,
        "rt_runtime_env": {k: v for k, v in sorted(os.environ.items()) if k.startswith("ESB_RT_RUNTIME_")},
        "compose": compose,
        "local": local,
        "compose_over_local": ratios,
        "load_average_1min": {"before": round(load_before[0], 2), "after": round(load_after[0], 2)},
        "targets": "compose <= 1 % missed and 0 holds over 110 s, within 2x of local on each figure",
    }
    write_results(args.out, result)
    for side in ("compose", "local"):
        f = result[side]
        print(
            f"{side:8s} missed {f['missed_deadlines_percent']:.2f} %  holds {f['holds']}  round trip p50 "
            f"{f['round_trip_p50_us']} us  p99 {f['round_trip_p99_us']} us  scheduling {f['sched_fifo_priority']}"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
