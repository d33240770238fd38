"""The 3 ms loop under `docker compose` against a local `esb up`, in one invocation (issue 14).

    python bench/compose_loop.py [--seconds 110] [--rt auto|on|off] [--image esb-stack:latest]
                                 [--out results/compose_loop.json] [--keep DIR] [--no-build]

1. compose: a project of its own (unique name, fresh credentials and logs folder in a temporary folder,
   as the docker tests do) plays the paper's experiment in real time (no lockstep); with --rt on (auto:
   when the host has RT group scheduling, esb_runtime.realtime.rt_group_scheduling) the real-time
   override docker-compose.rt.yml is added. From the moment every service is alive it runs for --seconds
   of wall time, then `down` (the recorder finishes its file), and the recorder's log is read.
2. local: `esb up --until SECONDS --log FILE` (real time, its default SCHED_FIFO priorities) on its own
   router port, and its log is read the same way.
Both logs give: missed deadlines (no command within 3 ms of a state, in % of the states), watchdog holds,
and the robot's round trip (JointState.command_latency_us, state published -> its command applied) p50 and
p99, as `esb log info` computes them. Also the scheduling each compose service reported (ServiceStatus).
Needs a Docker engine with compose and the image: when the image is missing it is built first, as the README
says (docker/build-offline-base.sh: root and debootstrap, minutes), unless --no-build; when it cannot be built
here, or Docker or compose is missing, it stops with one line saying what to run. A compose or `esb up`
command that fails stops it with that command's own output. Run it on a quiet machine for figures to compare
(the results say what else was running: the load average).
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

from esb_runtime.realtime import rt_group_scheduling

ROOT = Path(__file__).resolve().parent.parent
ALIVE_TIMEOUT_S = 240


BUILD_SCRIPT = ROOT / "docker" / "build-offline-base.sh"
OUTPUT_TAIL = 3000  # characters of a failed command's output shown


def compose_command() -> list[str] | None:
    """`docker compose` (the plugin) or `docker-compose`; None when neither is installed."""
    if subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    return None


def run(cmd: list[str], what: str, **kwargs) -> subprocess.CompletedProcess:
    """`cmd`, its output captured; on failure SystemExit with `what`, the exit code and the output's end."""
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    except subprocess.TimeoutExpired as exc:
        raise SystemExit(f"compose_loop: {what} did not finish in {exc.timeout:g} s") from None
    if done.returncode != 0:
        output = (done.stdout + done.stderr).strip()[-OUTPUT_TAIL:] or "(no output)"
        raise SystemExit(f"compose_loop: {what} failed (exit code {done.returncode}):\n{output}")
    return done


def preflight(image: str, build: bool) -> list[str]:
    """The compose command, once Docker answers and `image` exists (built first when it can be, see the module
    docstring); SystemExit with one line saying what to do otherwise."""
    if shutil.which("docker") is None:
        raise SystemExit("compose_loop: docker is not installed; install Docker Engine and its compose plugin")
    info = subprocess.run(["docker", "info"], capture_output=True, text=True)
    if info.returncode != 0:
        why = (info.stderr.strip().splitlines() or ["no answer"])[-1]
        raise SystemExit(f"compose_loop: the Docker engine does not answer ({why}); start it (systemctl start docker)")
    compose = compose_command()
    if compose is None:
        raise SystemExit("compose_loop: neither `docker compose` nor docker-compose is installed; install one")
    if subprocess.run(["docker", "image", "inspect", image], capture_output=True).returncode == 0:
        return compose
    how = f"ESB_IMAGE={image} sudo bash docker/build-offline-base.sh (README: Building without a container registry)"
    if not build:
        raise SystemExit(f"compose_loop: no image {image}; build it first: {how}")
    if os.geteuid() != 0 or shutil.which("debootstrap") is None:
        raise SystemExit(f"compose_loop: no image {image}, and building it needs root and debootstrap: {how}")
    print(f"compose_loop: no image {image}; building it with {BUILD_SCRIPT.relative_to(ROOT)} (minutes)", flush=True)
    done = subprocess.run(["bash", str(BUILD_SCRIPT)], env={**os.environ, "ESB_IMAGE": image})
    if done.returncode != 0:
        script = BUILD_SCRIPT.relative_to(ROOT)
        raise SystemExit(f"compose_loop: {script} failed (exit code {done.returncode}); its output is above")
    return compose


def figures(path: Path, scenario_end_s: float) -> dict:
    """The loop's figures from a recorded log (esb_tools.logs.info), and what each service reported;
    `holds_in_scenario`: the holds before the simulation time reached `scenario_end_s` (the stop follows)."""
    from esb_runtime.service import SCHED_FIFO_COUNTER
    from esb_tools.logs.info import summarize
    from esb_tools.logs.read import LogFile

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
        "missed_deadlines_percent": round(c.missed_deadlines_percent, 3),  # the stop apart (esb log info)
        "missed_at_stop": c.missed_at_stop,
        "holds": len(c.holds),
        "holds_in_scenario": sum(1 for hold in c.holds if hold.sim_t < scenario_end_s),
        "round_trip_p50_us": us(c.robot_round_trip_median_ms),
        "round_trip_p99_us": us(c.robot_round_trip_p99_ms),
        "late_cycles": c.late_cycles,
        "period_p99_ms": round(c.period_p99_ms, 3),
        "log_duration_s": round(info.duration_s, 1),
        "log_file_mb": round(info.file_bytes / 1e6, 2),
        "log_payload_mb": round(sum(ch.payload_bytes for ch in info.channels) / 1e6, 2),
        "sched_fifo_priority": {k: int(v) for k, v in sorted(scheduling.items())},
    }


def run_compose(compose: list[str], seconds: float, rt: bool, image: str, work: Path) -> dict:
    name = f"esbbench{uuid.uuid4().hex[:8]}"
    secrets, logs = work / "secrets", work / "logs"
    logs.mkdir()
    run([sys.executable, str(ROOT / "docker" / "gen_credentials.py"), "--dir", str(secrets)], "gen_credentials.py")
    env = {
        **os.environ,
        "ESB_IMAGE": image,
        "ESB_SECRETS": str(secrets),
        "ESB_LOGS": str(logs),
        "ESB_FOXGLOVE_PUBLISH": "127.0.0.1:",
        "ESB_SCENARIO": "paper",
    }
    files = ["-f", str(ROOT / "docker-compose.yml")] + (["-f", str(ROOT / "docker-compose.rt.yml")] if rt else [])
    base = [*compose, *files, "-p", name]
    try:
        run([*base, "up", "-d"], f"`{' '.join(compose)} up -d` (project {name})", env=env, timeout=300)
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
    found = sorted(logs.glob("*.mcap"))
    if len(found) != 1:
        raise SystemExit(f"compose_loop: expected one recording in {logs}, found {len(found)}")
    return figures(found[0], seconds)


def run_local(seconds: float, work: Path) -> dict:
    log = work / "local.mcap"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cmd = [sys.executable, "-m", "esb_supervisor", "up", "--until", f"{seconds:g}", "--log", str(log)]
    print(f"compose_loop: local esb up for {seconds:g} s", flush=True)
    run([*cmd, "--connect", endpoint], "the local esb up", timeout=seconds + 300)
    return figures(log, seconds)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=110.0, help="run length of each side [s] (default 110)")
    parser.add_argument("--rt", choices=("auto", "on", "off"), default="auto", help="add docker-compose.rt.yml")
    parser.add_argument("--image", default=os.environ.get("ESB_IMAGE", "esb-stack:latest"))
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "compose_loop.json")
    parser.add_argument("--keep", type=Path, metavar="DIR", help="copy both logs here (compose.mcap, local.mcap)")
    parser.add_argument("--no-build", action="store_true", help="stop, not build, when the image is missing")
    args = parser.parse_args(argv)
    compose_cmd = preflight(args.image, build=not args.no_build)
    rt = args.rt == "on" or (args.rt == "auto" and rt_group_scheduling())
    with tempfile.TemporaryDirectory(prefix="compose_loop-") as tmp:
        work = Path(tmp)
        (work / "compose").mkdir()
        (work / "local").mkdir()
        load_before = os.getloadavg()
        compose = run_compose(compose_cmd, args.seconds, rt, args.image, work / "compose")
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
        "targets": "each side: 0 holds before the scenario's end (holds_in_scenario; the paper's 110 s of simulation), "
        "at most 0.3 % missed deadlines",
    }
    write_results(args.out, result)
    for side in ("compose", "local"):
        f = result[side]
        print(
            f"{side:8s} missed {f['missed_deadlines_percent']:.2f} %  holds {f['holds']} "
            f"(before the scenario's end {f['holds_in_scenario']})  round trip p50 "
            f"{f['round_trip_p50_us']} us  p99 {f['round_trip_p99_us']} us  scheduling {f['sched_fifo_priority']}"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
