"""Recorder benchmark: sustained message rate without drops, bytes per second and CPU share.

    python bench/recorder.py [--nominal-s 10] [--out results/recorder.json]

1. Nominal mix (333 Hz joint state + command + controller status, 30 Hz 320x240 rgb8 images) for
   --nominal-s seconds: file bytes per second of run and the recorder's CPU share (/proc/<pid>/stat).
2. Ramp: ~300-byte joint states at increasing rates, 2 s per step; a step is sustained when the
   recorder stored every message sent and dropped none (its ServiceStatus counters).
Everything runs on loopback: a router in this process, the recorder as `python -m esb_supervisor record`.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh
from bench_support import free_port, service_env, write_results

from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.session import SessionConfig, open_session
from esb_testing.synthetic_log import SyntheticRun
from esb_tools.logs.read import open_log

RAMP_HZ = (1_000, 2_000, 5_000, 10_000, 20_000, 40_000)
STEP_S = 2.0
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime + stime


def start_recorder(path: Path, endpoint: str) -> subprocess.Popen:
    env = service_env(endpoint)
    return subprocess.Popen(
        [sys.executable, "-m", "esb_recorder", "--log", str(path)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)


def nominal(endpoint: str, directory: Path, duration_s: float) -> dict:
    path = directory / "nominal.mcap"
    proc = start_recorder(path, endpoint)
    with open_session(SessionConfig(connect=[endpoint])) as session:
        run = SyntheticRun(duration_s=duration_s, unknown_every=0)
        cpu0, t0 = None, 0.0

        # CPU is sampled around the publishing only (not the recorder's start-up and imports)
        def started() -> None:
            nonlocal cpu0, t0
            cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()

        sent = run.publish(session, on_start=started)
        cpu1, t1 = cpu_seconds(proc.pid), time.monotonic()
        assert cpu0 is not None, "publish() did not call on_start"
        time.sleep(0.5)
    stop(proc)
    with open_log(path) as log:
        summary = log.metadata()["recording_summary"]
        stats = log.summary.statistics
        if stats is None:
            raise SystemExit(f"{path}: the recorder wrote no statistics record")
        recorded = stats.message_count
    return {
        "duration_s": round(t1 - t0, 3),
        "messages_sent": sum(sent.values()),
        "messages_recorded": recorded,
        "recorder_dropped": int(summary["dropped_messages"]),
        "file_bytes": path.stat().st_size,
        "file_bytes_per_s": round(path.stat().st_size / (t1 - t0)),
        "payload_bytes_per_s": round(int(summary["bytes"]) / (t1 - t0)),
        "recorder_cpu_share": round((cpu1 - cpu0) / (t1 - t0), 3),  # 1.0 = one core
    }


class StatusWatch:
    """Latest recorder ServiceStatus counters."""

    def __init__(self, session: zenoh.Session) -> None:
        self.counters: dict[str, float] = {}
        self._sub = session.declare_subscriber(topics.service_status_key("recorder"), zenoh.handlers.RingChannel(1))

    def latest(self, wait_s: float = 1.2) -> dict[str, float]:
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            sample = self._sub.try_recv()
            if sample is not None:
                msg = pb.ServiceStatus.FromString(sample.payload.to_bytes())
                self.counters = dict(msg.counters)
            time.sleep(0.05)
        return self.counters


def ramp(endpoint: str, directory: Path) -> list[dict]:
    proc = start_recorder(directory / "ramp.mcap", endpoint)
    steps = []
    try:
        with open_session(SessionConfig(connect=[endpoint])) as session:
            watch = StatusWatch(session)
            key = topics.JOINT_STATE.key()
            pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK, express=True)
            # zenoh's stub types matching_status as a bool; it is a MatchingStatus
            while not pub.matching_status.matching:  # type: ignore[attr-defined]
                time.sleep(0.05)
            time.sleep(0.3)
            payload = SyntheticRun().state(1, 0.0, False).SerializeToString()
            for rate in RAMP_HZ:
                before = watch.latest()
                cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
                sent = 0
                while (elapsed := time.monotonic() - t0) < STEP_S:
                    due = int(elapsed * rate) + 1
                    while sent < due:
                        sent += 1
                        pub.put(payload, attachment=topics.attachment(sent, 0.0, time.time_ns()))
                    time.sleep(0.001)
                wall = time.monotonic() - t0
                cpu = cpu_seconds(proc.pid) - cpu0
                after = watch.latest(2.0)
                recorded = after.get("messages", 0) - before.get("messages", 0)
                dropped = after.get("dropped_messages", 0) - before.get("dropped_messages", 0)
                steps.append(
                    {
                        "target_hz": rate,
                        "sent_hz": round(sent / wall),
                        "recorded": int(recorded),
                        "sent": sent,
                        "dropped": int(dropped),
                        "recorder_cpu_share": round(cpu / wall, 3),
                    }
                )
                print(
                    f"  ramp {rate:>6} Hz: sent {sent / wall:8.0f} msg/s, recorded {int(recorded)}/{sent}, "
                    f"dropped {int(dropped)}, recorder CPU {cpu / wall:.2f}",
                    flush=True,
                )
                if recorded < sent or dropped:
                    break
    finally:
        stop(proc)
    return steps


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--nominal-s", type=float, default=10.0)
    parser.add_argument("--out", type=Path, default=Path("results/recorder.json"))
    args = parser.parse_args()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with (
        open_session(SessionConfig(mode="router", listen=[endpoint], connect=[])),
        tempfile.TemporaryDirectory() as tmp,
    ):
        print(f"nominal mix for {args.nominal_s:g} s ...", flush=True)
        mix = nominal(endpoint, Path(tmp), args.nominal_s)
        print(json.dumps(mix, indent=2))
        print("ramp ...", flush=True)
        steps = ramp(endpoint, Path(tmp))
    sustained = max((s["sent_hz"] for s in steps if s["recorded"] >= s["sent"] and not s["dropped"]), default=0)
    result = {
        "nominal_mix": mix,
        "ramp": steps,
        "sustained_msgs_per_s_without_drops": sustained,
        "machine": f"{os.cpu_count()} cores",
        "python": sys.version.split()[0],
    }
    write_results(args.out, result)
    print(
        f"sustained without drops: {sustained} msg/s; nominal mix: {mix['file_bytes_per_s'] / 1e6:.2f} MB/s "
        f"of file, recorder CPU {mix['recorder_cpu_share']:.2f} of a core; written {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
