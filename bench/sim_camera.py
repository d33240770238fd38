"""Simulator benchmark: missed 3 ms deadlines in realtime mode with the camera on and off.

    python bench/sim_camera.py [--until 6] [--runs 1] [--camera-hz 30] [--camera-size 320x240]

Runs `python -m esb_simulator --until S` against a router in this process, once with the camera at
--camera-hz and once with it off, and prints the simulator's last ServiceStatus counters (cycles,
deadline_misses, lateness) and the camera service's (frames, render time) for each run.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import zenoh
from bench_support import free_port, service_env

from esb_runtime import topics
from esb_runtime.session import SessionConfig, open_session


def run(until_s: float, camera_hz: float, size: str) -> dict[str, dict[str, float]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(SessionConfig(mode="router", listen=[endpoint], connect=[]))
    last: dict[str, dict[str, float]] = {}
    subs = {
        name: router.declare_subscriber(topics.service_status_key(name), zenoh.handlers.FifoChannel(256))
        for name in ("simulator", "camera")
    }
    try:
        env = service_env(endpoint)
        subprocess.run(
            [
                sys.executable,
                "-m",
                "esb_simulator",
                "--until",
                str(until_s),
                "--camera-hz",
                str(camera_hz),
                "--camera-size",
                size,
            ],
            env=env,
            check=True,
            timeout=until_s * 10 + 60,
        )
        for name, sub in subs.items():
            while (sample := sub.try_recv()) is not None:
                last[name] = dict(topics.decode(topics.SERVICE_STATUS, sample.payload.to_bytes()).counters)
    finally:
        router.close()
    return last


def summary(counters: dict[str, dict[str, float]]) -> dict[str, float]:
    sim = counters.get("simulator", {})
    cycles = sim.get("cycles", 0)
    kept = ("cycles", "deadline_misses", "lateness_ms_mean", "lateness_ms_max")
    out: dict[str, float] = {k: sim[k] for k in kept if k in sim}
    out["miss_percent"] = round(100 * sim.get("deadline_misses", 0) / cycles, 3) if cycles else float("nan")
    out.update({f"camera.{k}": v for k, v in counters.get("camera", {}).items()})
    out.update({k: v for k, v in sim.items() if k.startswith("camera_")})
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--until", type=float, default=6.0)
    p.add_argument("--runs", type=int, default=1)
    p.add_argument("--camera-hz", type=float, default=30.0)
    p.add_argument("--camera-size", default="320x240")
    a = p.parse_args()
    for i in range(a.runs):
        for hz in (a.camera_hz, 0.0):
            print(json.dumps({"run": i, "camera_hz": hz, **summary(run(a.until, hz, a.camera_size))}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
