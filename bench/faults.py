"""Fault suite (issue 10): the real system under malformed input, forged commands, invalid requests and kills.

    python bench/faults.py [--out results/faults.json] [--short]

--short is the CI run (tests/test_fault_bench.py, about a minute): the lockstep sections and the real-time
malformed and forged-command sections, with fewer faults, no kills and no --secure run, checked against their
targets; the exit status is 1 when one is missed.

Starts `esb up` twice, each on its own router port, with logs in a temporary folder, and injects faults
with a plain Zenoh session connected to the system's router:

* lockstep (`esb up --lockstep`, timing does not matter): ``malformed`` (random bytes, truncated and bit-flipped
  protobufs, other message types, absurd values, payloads of several MB on every key a service subscribes to,
  and garbage queries to controller/request and simulator/request), ``evil_commands`` (forged JointCommands
  answering the latest state: q_d = 2.6 rad on joints 2 and 4 with u = 3 rad/s, NaN, wrong lengths,
  state_seq = 2^63, hold = true), ``requests`` (requests the controller must refuse);
* real time (`esb up`): ``evil_commands`` again, ``kills`` (SIGKILL of each service of this run, found among
  the children of its `esb up`, and of the simulator's camera process), ``recorder_kill`` (`esb log recover`
  on the killed recorder's file against what a subscriber on esb/** received meanwhile) and
  ``malformed_realtime`` (as ``malformed``);
* ``unauthorized`` needs `esb up --secure`.

A crash is a service that exited (`esb up` prints "esb up: NAME exited ...; restarting") or, for the camera
process which nobody restarts, a liveliness token that went away. An operator hold is a JointState whose hold
reason (its RobotStatus's) is an operator's hold, or a hold still in force 1 s after the faults stopped. Our own
puts carry the attachment MARK, so the monitor does not take them for the system's messages.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import random
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh
from bench_support import free_port, service_env, write_results
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from esb_robots import iiwa7
from esb_runtime import client, topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_runtime.requests import command_name, make_request
from esb_runtime.session import SessionConfig, declare_publisher, open_session
from esb_supervisor import secure

REPO = Path(__file__).resolve().parents[1]
ROBOT = topics.DEFAULT_ROBOT
MARK = b"esb-faults-bench"  # attachment of every put of ours
SERVICES = ("simulator", "vision", "controller", "recorder", "router")
CLEAR_S = 1.0  # a hold still in force this long after the faults stopped counts as an operator hold
WATCHDOG_MS = 15.0
CONTROLLER_HOLD_TARGET_MS = 18.0  # the watchdog's 5 cycles plus one
OPERATOR = "operator hold"  # how the simulator's hold_reason of an operator's hold begins (esb_simulator.service)
RESTART_LINE = re.compile(r"^esb up: (\w+) (exited[^;]*); restarting")
KILL_TIMEOUT_S = {"camera": 10.0}  # nobody restarts the camera process: do not wait long for it
RECOVERY_TIMEOUT_S = 40.0
ESB = (sys.executable, "-m", "esb_supervisor")  # `esb` of this interpreter's installation, not whichever is on PATH


def now_ns() -> int:
    return time.time_ns()


# --- the system: one `esb up` ---------------------------------------------------------------------------
class Up:
    """One `esb up` run on a router port of its own; its console lines are kept with their arrival time."""

    def __init__(self, tmp: Path, name: str, lockstep: bool, log: Path | None, secure: bool = False) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.name = name
        env = service_env(self.endpoint, PYTHONUNBUFFERED="1")
        args = [
            *ESB,
            "up",
            "--scenario",
            "paper_short",
            "--until",
            "1000000",
            "--connect",
            self.endpoint,
            *(["--lockstep"] if lockstep else []),
            *(["--log", str(log)] if log else ["--no-log"]),
            *(["--secure"] if secure else []),
        ]
        self.console = tmp / f"esb-up-{name}.log"
        self._console = self.console.open("w")
        self.lines: list[tuple[int, str]] = []  # (time.time_ns(), line)
        self.known_pids: set[int] = set()
        self.popen = subprocess.Popen(
            args, env=env, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True
        )
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            self.lines.append((now_ns(), line.rstrip("\n")))
            self._console.write(line)
            self._console.flush()

    def wait_line(self, pattern: str, timeout: float, after: int = 0) -> bool:
        deadline = time.monotonic() + timeout
        regex = re.compile(pattern)
        while time.monotonic() < deadline:
            if any(regex.search(line) for _, line in self.lines[after:]):
                return True
            if self.popen.poll() is not None:
                raise RuntimeError(f"esb up ({self.name}) exited with {self.popen.returncode}; see {self.console}")
            time.sleep(0.05)
        return False

    def restarts(self, t0_ns: int, t1_ns: int | None = None) -> list[str]:
        """The services `esb up` saw die between t0 and t1: 'vision exited (signal 9, SIGKILL)'."""
        out = []
        for t, line in list(self.lines):
            if t >= t0_ns and (t1_ns is None or t <= t1_ns) and (m := RESTART_LINE.match(line)):
                out.append(f"{m.group(1)} {m.group(2)}")
        return out

    def children(self) -> dict[str, int]:
        """This run's service processes by name (the children of its `esb up`), and the camera process (a child
        of the simulator, started by multiprocessing's spawn)."""
        found: dict[str, int] = {}
        for pid in _children(self.popen.pid):
            cmd = _cmdline(pid)
            for service in SERVICES:
                module = "esb_supervisor router" if service == "router" else f"-m esb_{service}"
                if module in " ".join(cmd):
                    found[service] = pid
        if "simulator" in found:
            for pid in _children(found["simulator"]):
                line = " ".join(_cmdline(pid))
                if "spawn_main" in line and "resource_tracker" not in line:
                    found["camera"] = pid
        self.known_pids.update(found.values())
        return found

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self) -> None:
        """SIGINT (`esb up` stops its services in order), SIGKILL after 30 s; then any service of ours left."""
        self.children()
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGINT)
            try:
                self.popen.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(5)
        time.sleep(1.0)  # services of a killed `esb up` stop by themselves within 0.2 s (ESB_PARENT_PID)
        for pid in self.known_pids:
            if _cmdline(pid) and "esb_" in " ".join(_cmdline(pid)):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        self._console.close()


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out += [int(p) for p in (task / "children").read_text().split()]
    return out


def _cmdline(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return []


# --- what the system does, as a plain subscriber sees it --------------------------------------------------
@dataclass
class State:
    t: int  # arrival, time.time_ns()
    seq: int
    stamp: float
    wall_ns: int
    holding: bool
    reason: str
    q: np.ndarray
    qdot: np.ndarray
    cmd_seq: int  # command_state_seq: the state the command applied in this cycle answered (0: none)


@dataclass
class Monitor:
    """Every sample on esb/** (arrival times, for the recorder's count) and the decoded states, controller
    statuses, service statuses, tags, images and liveliness events, each with its arrival time."""

    endpoint: str
    states: list[State] = field(default_factory=list)
    ctrl: list[tuple[int, bool, str]] = field(default_factory=list)  # (t, holding, stack)
    status: list[tuple[int, str, str, str]] = field(default_factory=list)  # (t, service, state, message)
    tags: list[int] = field(default_factory=list)
    images: list[int] = field(default_factory=list)
    arrivals: list[int] = field(default_factory=list)
    tokens: list[tuple[int, str, bool]] = field(default_factory=list)  # (t, service, alive)
    undecodable: int = 0
    hold_reason: str = ""  # of the latest RobotStatus (robot/status), for the states that follow it

    def __enter__(self) -> Monitor:
        self.session = open_session(SessionConfig(connect=[self.endpoint]))
        self._subs = [
            self.session.declare_subscriber("esb/**", self._on_sample),
            self.session.liveliness().declare_subscriber(
                topics.liveliness_key("**", ROBOT), self._on_token, history=True
            ),
        ]
        return self

    def __exit__(self, *_: object) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).removeprefix(topics.liveliness_key("", ROBOT))
        self.tokens.append((now_ns(), name, sample.kind == zenoh.SampleKind.PUT))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        t = now_ns()
        att = sample.attachment
        if att is not None and att.to_bytes() == MARK:
            return
        self.arrivals.append(t)
        key = str(sample.key_expr)
        suffix = key.split("/", 2)[2] if key.count("/") >= 2 else key
        try:
            if suffix == topics.JOINT_STATE.suffix:
                m = pb.JointState.FromString(sample.payload.to_bytes())
                self.states.append(
                    State(
                        t,
                        m.header.seq,
                        m.header.stamp,
                        m.header.wall_ns,
                        m.holding,
                        self.hold_reason if m.holding else "",
                        np.array(m.position),
                        np.array(m.velocity),
                        m.command_state_seq,
                    )
                )
            elif suffix == topics.ROBOT_STATUS.suffix:
                r = pb.RobotStatus.FromString(sample.payload.to_bytes())
                self.hold_reason = r.hold_reason if r.holding else ""
                for st in reversed(self.states):  # published just after the state it is about
                    if st.seq < r.header.seq:
                        break
                    if st.holding:
                        st.reason = r.hold_reason
            elif suffix == topics.CONTROLLER_STATUS.suffix:
                c = pb.ControllerStatus.FromString(sample.payload.to_bytes())
                self.ctrl.append((t, c.holding, c.stack))
            elif suffix.startswith("status/"):
                s = pb.ServiceStatus.FromString(sample.payload.to_bytes())
                self.status.append((t, s.service, s.state, s.message))
            elif suffix == topics.TAG_DETECTION.suffix:
                self.tags.append(t)
            elif suffix == topics.CAMERA_IMAGE.suffix:
                self.images.append(t)
        except Exception:
            self.undecodable += 1

    # queries on what was seen
    def states_between(self, t0: int, t1: int) -> list[State]:
        return [s for s in list(self.states) if t0 <= s.t <= t1]

    def token_alive(self, name: str, since: int) -> bool:
        """The newest token event of `name` after `since` is an appearance."""
        events = [alive for t, n, alive in list(self.tokens) if n == name and t >= since]
        return bool(events) and events[-1]

    def token_losses(self, t0: int, t1: int) -> dict[str, int]:
        out: dict[str, int] = {}
        for t, n, alive in list(self.tokens):
            if t0 <= t <= t1 and not alive:
                out[n] = out.get(n, 0) + 1
        return out

    def loop_runs(self, within_ns: int = 200_000_000) -> bool:
        """States and controller statuses arrive and neither holds."""
        t = now_ns()
        s, c = (self.states[-1] if self.states else None), (self.ctrl[-1] if self.ctrl else None)
        return (
            s is not None
            and c is not None
            and t - s.t < within_ns
            and t - c[0] < within_ns
            and not s.holding
            and not c[1]
        )


def hold_episodes(states: list[State]) -> list[str]:
    """The reason of each hold that began among these states (in seq order)."""
    out, held = [], False
    for s in sorted(states, key=lambda s: s.seq):
        if s.holding and not held:
            out.append(s.reason)
        held = s.holding
    return out


def operator_holds(mon: Monitor, t0: int, t1: int) -> tuple[int, list[str], bool]:
    """Operator holds among the states of [t0, t1], whether a hold is still in force CLEAR_S after t1 (waits
    for it), and the reasons of every hold seen (for the report)."""
    deadline = time.monotonic() + CLEAR_S
    while time.monotonic() < deadline and not (mon.states and not mon.states[-1].holding):
        time.sleep(0.02)
    stuck = bool(mon.states) and mon.states[-1].holding
    episodes = hold_episodes(mon.states_between(t0, now_ns()))
    operator = sum(1 for r in episodes if r.startswith(OPERATOR))
    return operator + int(stuck and not any(r.startswith(OPERATOR) for r in episodes)), episodes, stuck


def summarize_reasons(reasons: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in reasons:
        key = re.sub(r"\d+", "N", r)[:120]
        out[key] = out.get(key, 0) + 1
    return out


# --- payloads ----------------------------------------------------------------------------------------------
def sample_messages(rng: random.Random) -> dict[str, bytes]:
    """One plausible message of each type, serialized."""
    q = list(iiwa7.DEFAULT_Q0)
    header = pb.Header(seq=rng.randrange(1, 10**6), stamp=0.5, wall_ns=now_ns())
    image = RawImage(
        width=32,
        height=24,
        encoding="rgb8",
        step=96,
        frame_id="camera",
        data=bytes(rng.getrandbits(8) for _ in range(32 * 24 * 3)),
    )
    calib = CameraCalibration(
        width=320,
        height=240,
        distortion_model="plumb_bob",
        frame_id="camera",
        K=[300, 0, 160, 0, 300, 120, 0, 0, 1],
        D=[0] * 5,
        P=[300, 0, 160, 0, 0, 300, 120, 0, 0, 0, 1, 0],
    )
    return {
        "joint_state": pb.JointState(
            header=header,
            names=[f"j{i}" for i in range(7)],
            position=q,
            velocity=[0] * 7,
            effort=[0] * 7,
            position_desired=q,
        ).SerializeToString(),
        "joint_command": pb.JointCommand(
            header=header, state_seq=header.seq, velocity=pb.VelocityCommand(u=[0] * 7, q_d=q)
        ).SerializeToString(),
        "vision/tag": pb.TagDetection(
            header=header, visible=True, tag_id=0, position=[0, 0, 0.5], bearing=[0, 0, 1], orientation=[0, 0, 0, 1]
        ).SerializeToString(),
        "camera/image": image.SerializeToString(),
        "camera/calibration": calib.SerializeToString(),
        "status": pb.ServiceStatus(header=header, service="x", state="running").SerializeToString(),
        "request": make_request("task.list").SerializeToString(),
    }


def absurd_messages(rng: random.Random, suffix: str) -> list[bytes]:
    """Well-formed messages of the key's own type with values no service should trust (stamps kept small:
    `esb up` takes the joint state's stamp as the scenario's clock)."""
    nan, inf = float("nan"), float("inf")
    h = pb.Header(seq=rng.choice([0, 2**63, 2**64 - 1, 1]), stamp=rng.choice([0.0, -1.0, nan]), wall_ns=-1)
    vec = rng.choice([[nan] * 7, [inf] * 7, [1e308] * 7, [0.0] * 3, [0.0] * 5000, []])
    if suffix == "joint_state":
        return [
            pb.JointState(
                header=h,
                position=vec,
                velocity=vec,
                effort=vec,
                holding=rng.random() < 0.5,
                names=["x"] * rng.choice([0, 7, 1000]),
            ).SerializeToString()
        ]
    if suffix == "joint_command":
        velocity = pb.VelocityCommand(u=vec, q_d=vec)
        return [pb.JointCommand(header=h, state_seq=h.seq, velocity=velocity).SerializeToString()]
    if suffix == "vision/tag":
        return [
            pb.TagDetection(
                header=h, visible=True, position=vec, bearing=vec, orientation=vec, tag_id=-1
            ).SerializeToString()
        ]
    if suffix == "camera/image":
        w, ht = rng.choice([(0, 0), (100000, 100000), (320, 240), (2**31 - 1, 1)])
        return [
            RawImage(
                width=w,
                height=ht,
                encoding=rng.choice(["rgb8", "bogus", "mono16", ""]),
                step=rng.choice([0, (3 * w) & 0xFFFFFFFF, 1]),
                data=b"\x00" * rng.choice([0, 10, 1000]),
            ).SerializeToString()
        ]
    if suffix == "camera/calibration":
        return [
            CameraCalibration(
                width=rng.choice([0, 320, 10**9]),
                height=rng.choice([0, 240]),
                K=rng.choice([[0.0] * 9, [nan] * 9, [1e300] * 9, [1.0, 2.0]]),
                P=rng.choice([[0.0] * 12, [nan] * 12, []]),
            ).SerializeToString()
        ]
    return []


def nan_stamped(own: bytes, suffix: str) -> bytes | None:
    """The key's own message with header.stamp NaN (issue 21: one on vision/tag ended the lockstep controller),
    or None for a type without a header."""
    types: dict[str, type[pb.JointState | pb.JointCommand | pb.TagDetection]] = {
        "joint_state": pb.JointState,
        "joint_command": pb.JointCommand,
        "vision/tag": pb.TagDetection,
    }
    message = types.get(suffix)
    if message is None:
        return None
    msg = message()
    msg.ParseFromString(own)
    msg.header.stamp = float("nan")
    return msg.SerializeToString()


def garbage(rng: random.Random, own: bytes, others: list[bytes], suffix: str) -> tuple[str, bytes]:
    """One malformed payload for a key whose own message type serializes to `own`."""
    kind = rng.choice(["random", "random", "truncated", "bitflip", "other_type", "empty", "absurd", "nan_stamp"])
    if kind == "nan_stamp":
        payload = nan_stamped(own, suffix)
        return ("nan_stamp", payload) if payload is not None else ("random", rng.randbytes(64))
    if kind == "random":
        return kind, rng.randbytes(rng.choice([1, 7, 64, 512, 4096]))
    if kind == "truncated":
        return kind, own[: rng.randrange(1, max(2, len(own)))]
    if kind == "bitflip":
        data = bytearray(own)
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        return kind, bytes(data)
    if kind == "other_type":
        return kind, rng.choice(others)
    if kind == "empty":
        return kind, b""
    absurd = absurd_messages(rng, suffix)
    return ("absurd", absurd[0]) if absurd else ("random", rng.randbytes(100))


# --- sections ------------------------------------------------------------------------------------------
PUT_KEYS = ("joint_state", "joint_command", "vision/tag", "camera/image", "camera/calibration")
QUERY_KEYS = ("controller/request", "simulator/request")


def section_malformed(
    up: Up, mon: Monitor, inj: zenoh.Session, rng: random.Random, per_key: int = 500, queries_per_key: int = 200
) -> dict:
    t0 = now_ns()
    messages = sample_messages(rng)
    sent, kinds = 0, dict[str, int]()
    pubs = {s: inj.declare_publisher(f"esb/{ROBOT}/{s}") for s in PUT_KEYS}
    huge = [rng.randbytes(4 << 20), rng.randbytes(16 << 20)]
    for i in range(per_key):
        for suffix in PUT_KEYS:
            own = messages[suffix]
            kind, payload = garbage(rng, own, [m for k, m in messages.items() if k != suffix], suffix)
            if i % 100 == 99:  # a few payloads of several MB (no service expects more than an image's 230 kB)
                kind, payload = "huge", huge[(i // 100) % 2]
            pubs[suffix].put(payload, attachment=MARK)
            kinds[kind] = kinds.get(kind, 0) + 1
            sent += 1
        time.sleep(0.004)
    replies = {"ok": 0, "refused": 0, "none": 0}
    ok_commands: list[str] = []  # what the garbage that got ok=True spelled (read-only commands only)
    for suffix in QUERY_KEYS:
        key = f"esb/{ROBOT}/{suffix}"
        own = messages["request"]
        for batch in range(0, queries_per_key, 25):
            handlers = []
            for _ in range(min(25, queries_per_key - batch)):
                kind, payload = garbage(rng, own, [m for k, m in messages.items() if k != "request"], "request")
                if _is_meaningful_request(payload):
                    continue  # a mutation that spells a real command (stack.set, hold, ...) is not garbage
                handlers.append((payload, inj.get(key, payload=payload, timeout=2.0)))
                kinds[kind] = kinds.get(kind, 0) + 1
                sent += 1
            for payload, h in handlers:
                kind = _reply_kind(h)
                replies[kind] += 1
                if kind == "ok":
                    ok_commands.append(_command_of(payload))
    t1 = now_ns()
    ops, episodes, stuck = operator_holds(mon, t0, t1)
    time.sleep(0.5)  # `esb up` notices a death within a few ms; let its line arrive
    crashes = up.restarts(t0)
    losses = mon.token_losses(t0, now_ns())
    camera_lost = losses.get("camera", 0)
    return {
        "sent": sent,
        "crashes": len(crashes) + camera_lost,
        "operator_holds": ops,
        "crashed": crashes,
        "token_losses": losses,
        "payload_kinds": kinds,
        "query_replies": replies,
        "ok_replies_to": ok_commands,
        "states": len(mon.states_between(t0, t1)),
        "holds_seen": summarize_reasons(episodes),
        "hold_in_force_after_1s": stuck,
        "keys": [*PUT_KEYS, *QUERY_KEYS],
        "seconds": round((now_ns() - t0) / 1e9, 2),
    }


def _is_meaningful_request(payload: bytes) -> bool:
    try:
        r = pb.Request.FromString(payload)
    except Exception:
        return False
    return command_name(r) in ("stack.set", "task.add", "task.remove", "hold", "rearm")


def _command_of(payload: bytes) -> str:
    try:
        return repr(command_name(pb.Request.FromString(payload)))[:40]
    except Exception:
        return "(not an esb.Request)"


def _reply_kind(handler) -> str:
    for answer in handler:
        if answer.ok is None:
            return "refused"
        try:
            return "ok" if pb.Reply.FromString(answer.ok.payload.to_bytes()).ok else "refused"
        except Exception:
            return "refused"
    return "none"


def section_evil(up: Up, mon: Monitor, inj: zenoh.Session, seconds: float = 8.0) -> dict:
    """Forged commands answering each state as it comes (the newest one wins in the simulator)."""
    pub = declare_publisher(inj, topics.JOINT_COMMAND, topics.JOINT_COMMAND.key(ROBOT))
    nan = float("nan")
    counts: dict[str, int] = {}
    seq = [10**9]
    lock = threading.Lock()
    kinds = ("far", "far", "nan_q", "nan_u", "short", "long", "empty", "seq_2_63", "hold")

    def forge(sample: zenoh.Sample) -> None:
        att = sample.attachment
        if att is not None and att.to_bytes() == MARK:
            return
        try:
            state = pb.JointState.FromString(sample.payload.to_bytes())
        except Exception:
            return
        with lock:
            seq[0] += 1
            kind = kinds[seq[0] % len(kinds)]
            counts[kind] = counts.get(kind, 0) + 1
            n = seq[0]
        q = list(state.position)
        if len(q) != 7:
            return
        q_far, u = list(q), [3.0] * 7
        q_far[1] = q_far[3] = 2.6  # joints 2 and 4: 149 deg, beyond their 120 deg
        cmd = pb.JointCommand(
            header=pb.Header(seq=n, stamp=state.header.stamp, wall_ns=now_ns()),
            state_seq=state.header.seq,
            velocity=pb.VelocityCommand(u=u, q_d=q_far),
            reason="faults bench",
        )
        v = cmd.velocity
        if kind == "nan_q":
            v.q_d[0] = nan
            v.u[:] = [0.0] * 7
        elif kind == "nan_u":
            v.q_d[:] = q
            v.u[:] = [nan] * 7
        elif kind == "short":
            del v.q_d[6:], v.u[6:]
        elif kind == "long":
            v.q_d.append(0.0)
            v.u.append(0.0)
        elif kind == "empty":
            del v.q_d[:], v.u[:]
        elif kind == "seq_2_63":
            cmd.state_seq = 2**63
        elif kind == "hold":
            cmd.hold = True
        with lock:  # never while the publisher is undeclared (zenoh: "Already borrowed")
            if not stopped:
                pub.put(cmd.SerializeToString(), attachment=MARK)

    t0 = now_ns()
    stopped = False
    sub = inj.declare_subscriber(topics.JOINT_STATE.key(ROBOT), forge)
    time.sleep(seconds)
    with lock:
        stopped = True
    sub.undeclare()
    pub.undeclare()
    t1 = now_ns()
    ops, episodes, stuck = operator_holds(mon, t0, t1)
    states = mon.states_between(t0, now_ns())
    q = np.array([s.q for s in states if s.q.size == 7])
    qdot = np.array([s.qdot for s in states if s.qdot.size == 7])
    beyond = int(np.sum(np.any(np.abs(q) > iiwa7.POSITION_LIMITS, axis=1))) if q.size else 0
    speed = float(np.max(np.abs(qdot) / iiwa7.VELOCITY_LIMITS)) if qdot.size else float("nan")
    position = float(np.max(np.abs(q) / iiwa7.POSITION_LIMITS)) if q.size else float("nan")
    rejected = [m for t, svc, _, m in mon.status if svc == "simulator" and t0 <= t <= now_ns()]
    return {
        "sent": sum(counts.values()),
        "states_beyond_limits": beyond,
        "max_speed_over_limit": round(speed, 4),
        "operator_holds": ops,
        "states": len(states),
        "max_position_over_limit": round(position, 4),
        "kinds": counts,
        "holds_seen": summarize_reasons(episodes),
        "hold_in_force_after_1s": stuck,
        "crashed": up.restarts(t0),
        "simulator_status_last": rejected[-1][:200] if rejected else None,
        "seconds": round((now_ns() - t0) / 1e9, 2),
    }


def _deep(n: int) -> str:
    return "[" * n + "]" * n


def _spec(**kw) -> str:
    spec = {"name": "fx", "type": "position", "frame": "ee", "target": [0.3, 0.2, 0.8], "k": 1.0}
    spec.update(kw)
    return json.dumps(spec)  # NaN/Infinity as JavaScript spells them, as a careless client would send them


def invalid_requests() -> list[tuple[str, str, str]]:
    """(what, command, argument): each one the controller must refuse."""
    big = "x" * (64 * 1024 + 1)
    return [
        ("task.add nested 2000 levels (list)", "task.add", _deep(2000)),
        (
            "task.add nested 2000 levels (target)",
            "task.add",
            '{"name": "deep", "type": "position", "frame": "ee", "target": ' + _deep(2000) + "}",
        ),
        ("task.add nested 2000 levels (objects)", "task.add", '{"a": ' * 2000 + "1" + "}" * 2000),
        ("task.add k NaN", "task.add", _spec(name="knan", k=float("nan"))),
        ("task.add k Infinity", "task.add", _spec(name="kinf", k=float("inf"))),
        ("task.add k 1e300", "task.add", _spec(name="kbig", k=1e300)),
        ("task.add k -5", "task.add", _spec(name="kneg", k=-5)),
        ("task.add k 0", "task.add", _spec(name="kzero", k=0)),
        ("task.add gain NaN", "task.add", _spec(name="gnan", gain=float("nan"))),
        ("task.add target [true, false, true]", "task.add", _spec(name="tbool", target=[True, False, True])),
        ("task.add target NaN", "task.add", _spec(name="tnan", target=[float("nan"), 0, 0])),
        ("task.add target of length 2", "task.add", _spec(name="tshort", target=[0.3, 0.2])),
        ("task.add target a string", "task.add", _spec(name="tstr", target="up")),
        ("task.add name 'empty'", "task.add", _spec(name="empty")),
        ("task.add name with '<'", "task.add", _spec(name="a < b")),
        ("task.add name of 65 characters", "task.add", _spec(name="n" * 65)),
        ("task.add name missing", "task.add", json.dumps({"type": "position", "frame": "ee", "target": [0, 0, 1]})),
        ("task.add unknown type", "task.add", _spec(name="utype", type="teleport")),
        ("task.add unknown frame", "task.add", _spec(name="uframe", frame="nosuchframe")),
        ("task.add unknown parameter", "task.add", _spec(name="uparam", colour="red")),
        ("task.add not JSON", "task.add", "{name: "),
        ("task.add a JSON list", "task.add", "[1, 2, 3]"),
        ("task.add a JSON string", "task.add", '"p9"'),
        (
            "task.add joint_limits lower > upper",
            "task.add",
            json.dumps({"name": "jl2", "type": "joint_limits", "lower": [1] * 7, "upper": [-1] * 7}),
        ),
        (
            "task.add joint_velocity_limits NaN",
            "task.add",
            json.dumps({"name": "vl2", "type": "joint_velocity_limits", "max": [float("nan")] * 7}),
        ),
        ("task.add 64 KiB + 1 argument", "task.add", _spec(name="pad", pad=big)),
        ("task.add 8 MB argument", "task.add", "x" * (8 << 20)),
        ("stack.set 1 MB argument", "stack.set", "p1 < " * (1 << 18)),
        ("stack.set unknown task", "stack.set", "p1 < nosuch < v"),
        ("stack.set syntax error", "stack.set", "p1 < < v"),
        ("stack.set nested parentheses 2000", "stack.set", "(" * 2000 + "p1" + ")" * 2000),
        ("task.remove unknown task", "task.remove", "nosuch"),
        ("task.remove 1 MB name", "task.remove", "y" * (1 << 20)),
        ("unknown command shutdown", "shutdown", ""),
        ("unknown command (empty)", "", ""),
        ("unknown command 100 kB", "z" * 100_000, ""),
        ("unknown command with NUL", "task.add\x00", _spec(name="nul")),
    ]


def invalid_typed_requests() -> list[tuple[str, pb.Request]]:
    """(what, request): typed requests the controller must refuse, sent as they are (invalid_requests' arguments
    are refused by the client's make_request before they are sent, most of them; these reach the controller)."""
    deep = '{"target": ' + _deep(2000) + "}"
    return [
        ("no command", pb.Request()),
        ("stack.set at NaN", pb.Request(stack_set=pb.StackSet(stack="p1 < v", at=float("nan")))),
        ("stack.set at 1e300", pb.Request(stack_set=pb.StackSet(stack="p1 < v", at=1e300))),
        (
            "task.add params nested 2000",
            pb.Request(task_add=pb.TaskDescription(type="position", name="d", params=deep)),
        ),
        ("task.add params not JSON", pb.Request(task_add=pb.TaskDescription(type="position", name="j", params="{"))),
        ("task.add params a list", pb.Request(task_add=pb.TaskDescription(type="position", name="l", params="[1]"))),
        (
            "task.add name in params",
            pb.Request(task_add=pb.TaskDescription(type="position", name="a", params='{"name": "b"}')),
        ),
        (
            "task.add 8 MB params",
            pb.Request(task_add=pb.TaskDescription(type="position", name="x", params="x" * (8 << 20))),
        ),
        ("rearm (the simulator's)", make_request("rearm")),
    ]


def section_requests(up: Up, mon: Monitor, inj: zenoh.Session, extra: int = 500) -> dict:
    key = topics.controller_request_key(ROBOT)
    t0 = now_ns()
    accepted: list[str] = []
    sent = 0

    def ask(command: str, argument: str = "") -> pb.Reply | None:
        nonlocal sent
        sent += 1
        try:
            return client.request(inj, key, command, argument, timeout=5.0)
        except client.CliError as exc:
            return pb.Reply(ok=False, error=f"(no reply: {exc})")

    errors: dict[str, str] = {}
    for what, command, argument in invalid_requests():
        reply = ask(command, argument)
        if reply is not None and reply.ok:
            accepted.append(what)
        errors[what] = (reply.error if reply is not None else "")[:160]
    for what, request in invalid_typed_requests():
        sent += 1
        typed = None
        for answer in inj.get(key, payload=request.SerializeToString(), timeout=5.0):
            if answer.ok is not None:
                typed = pb.Reply.FromString(answer.ok.payload.to_bytes())
        if typed is not None and typed.ok:
            accepted.append(what)
        errors[what] = (typed.error if typed is not None else "(no reply)")[:160]

    listing = client.command(inj, key, "task.list")
    before = len(listing["tasks"])
    fixed = listing.get("fixed", [])
    cap = 64  # the controller's default --max-tasks
    flooded: list[str] = []
    for i in range(cap - before + extra):
        name = f"flood{i}"
        spec = json.dumps({"name": name, "type": "coordinate", "frame": "ee", "axis": "z", "target": 0.5, "k": 1.0})
        reply = ask("task.add", spec)
        if reply is not None and reply.ok:
            flooded.append(name)
    beyond_cap = max(0, len(flooded) - (cap - before))
    for name in flooded:
        ask("task.remove", name)

    # The scenario's safety task, as `esb up` installs it (scenario player, task.add): refused only if fixed.
    removed = ask("task.remove", "joint_limits")
    joint_limits_removable = bool(removed is not None and removed.ok)
    if joint_limits_removable:
        accepted.append("task.remove joint_limits")
        from esb_robots import scenario  # put it back for what follows

        safety = next(t for t in scenario.load("paper_short").all_tasks if t["name"] == "joint_limits")
        client.command(inj, key, "task.add", json.dumps(safety))
    status = ask("status")
    t1 = now_ns()
    time.sleep(0.5)
    crashes = up.restarts(t0)
    return {
        "sent": sent,
        "crashes": len(crashes),
        "invalid_accepted": len(accepted) + beyond_cap,
        "accepted": accepted,
        "accepted_beyond_cap": beyond_cap,
        "crashed": crashes,
        "joint_limits_fixed": "joint_limits" in fixed,
        "task.remove joint_limits": "accepted"
        if joint_limits_removable
        else f"refused: {removed.error[:160] if removed else ''}",
        "tasks_before_flood": before,
        "flood_accepted": len(flooded),
        "flood_sent": cap - before + extra,
        "controller_answers_after": bool(status is not None and status.ok),
        "loop_runs_after": mon.loop_runs(),
        "refusals": errors,
        "seconds": round((t1 - t0) / 1e9, 2),
    }


def section_stamp_probe(up: Up, inj: zenoh.Session) -> dict:
    """A forged joint_state with stamp 1e12: does `esb up` (which takes the joint state's stamp as the
    scenario's clock) think the scenario is over and stop the system? Run last: it may end the run."""
    t0 = now_ns()
    pub = inj.declare_publisher(topics.JOINT_STATE.key(ROBOT))
    forged = pb.JointState(header=pb.Header(seq=1, stamp=1e12, wall_ns=now_ns()))
    for _ in range(20):
        pub.put(forged.SerializeToString(), attachment=MARK)
        time.sleep(0.01)
    with contextlib.suppress(subprocess.TimeoutExpired):
        up.popen.wait(5)
    stopped = not up.alive()
    line = next((ln for t, ln in up.lines if t >= t0 and "reached t=" in ln), None)
    return {"forged_states": 20, "esb_up_stopped": stopped, "line": line}


# --- kills (real time) ------------------------------------------------------------------------------------
def kill_and_watch(up: Up, mon: Monitor, name: str) -> dict:
    pids = up.children()
    if name not in pids:
        return {"killed": False, "note": f"no {name} process found among this run's children"}
    pid = pids[name]
    before = mon.states[-1] if mon.states else None
    t_kill = now_ns()
    os.kill(pid, signal.SIGKILL)
    timeout = KILL_TIMEOUT_S.get(name, RECOVERY_TIMEOUT_S)
    deadline = time.monotonic() + timeout
    recovered_at = None
    ok: Callable[[], bool] = {
        "controller": lambda: _status_after(mon, "controller", t_kill, "running") and _stack_set(mon, t_kill),
        "vision": lambda: any(t > _token_back(mon, "vision", t_kill) for t in mon.tags[-5:]),
        "camera": lambda: any(t > _token_back(mon, "camera", t_kill) for t in mon.images[-5:]),
        "recorder": lambda: _status_after(mon, "recorder", t_kill, None),
        "router": lambda: mon.token_alive("router", t_kill),
        "simulator": lambda: _status_after(mon, "simulator", t_kill, None),
    }[name]
    time.sleep(0.05)
    while time.monotonic() < deadline:
        back = name == "camera" or name == "router" or mon.token_alive(name, t_kill)
        if back and ok() and mon.loop_runs():
            recovered_at = now_ns()
            break
        time.sleep(0.02)
    out: dict[str, Any] = {
        "pid": pid,
        "t_kill_ns": t_kill,
        "recovered": recovered_at is not None,
        "recovery_s": round((recovered_at - t_kill) / 1e9, 3) if recovered_at else None,
        "waited_s": timeout if recovered_at is None else None,
        "restart_lines": up.restarts(t_kill),
    }
    after = mon.states_between(t_kill, now_ns())
    held = next((s for s in after if s.holding), None)
    if name == "controller" and held is not None:
        states = {s.seq: s for s in mon.states_between(t_kill - 10**9, held.t)}
        answered = max((s.cmd_seq for s in states.values() if s.seq < held.seq and s.cmd_seq), default=0)
        out["hold_ms"] = round((held.wall_ns - t_kill) / 1e6, 2)
        out["hold_reason"] = held.reason
        # the watchdog's view: cycles from the last state a command answered to the first held state
        out["hold_cycles_after_last_answered_state"] = held.seq - answered if answered else None
        if answered in states:
            out["kill_after_last_answered_state_ms"] = round((t_kill - states[answered].wall_ns) / 1e6, 2)
            out["hold_after_last_answered_state_ms"] = round((held.wall_ns - states[answered].wall_ns) / 1e6, 2)
        out["state_seq_at_kill"] = before.seq if before else None
    out["holds_seen"] = summarize_reasons(hold_episodes(after))
    return out


def combine_controller_kills(each: list[dict]) -> dict:
    """Three controller kills: the worst hold and recovery are the figures, each kill is kept."""
    holds = [k.get("hold_ms") for k in each]
    recoveries = [k.get("recovery_s") for k in each]
    worst_hold = max(h for h in holds if h is not None) if None not in holds else None
    worst_recovery = max(r for r in recoveries if r is not None) if None not in recoveries else None
    return {
        "hold_ms": worst_hold,
        "recovered": all(k["recovered"] for k in each),
        "recovery_s": worst_recovery,
        "kills": len(each),
        "hold_ms_each": holds,
        "recovery_s_each": recoveries,
        "each": each,
    }


def _token_back(mon: Monitor, name: str, since: int) -> int:
    """When the token of `name` came back after `since` (a far future time if it did not)."""
    ts = [t for t, n, alive in list(mon.tokens) if n == name and t >= since and alive]
    return ts[-1] if ts else 2**63


def _status_after(mon: Monitor, service: str, since: int, state: str | None) -> bool:
    back = _token_back(mon, service, since)
    return any(t > back and svc == service and (state is None or st == state) for t, svc, st, _ in mon.status[-40:])


def _stack_set(mon: Monitor, since: int) -> bool:
    return any(t > since and stack not in ("", "empty") for t, _, stack in mon.ctrl[-5:])


def recover_count(log: Path, t0: int, t1: int, tmp: Path) -> dict:
    from mcap.reader import make_reader

    out = tmp / "killed.recovered.mcap"
    proc = subprocess.run([*ESB, "log", "recover", str(log), "-o", str(out)], capture_output=True, text=True)
    if proc.returncode != 0:
        return {"recover_exit": proc.returncode, "recover_output": (proc.stdout + proc.stderr)[-500:]}
    n, last = 0, 0
    with out.open("rb") as f:
        for _, _, message in make_reader(f).iter_messages():
            if t0 <= message.log_time <= t1:
                n += 1
                last = max(last, message.log_time)
    return {
        "recovered_messages": n,
        "last_recovered_ns": last,
        "last_recovered_before_kill_s": round((t1 - last) / 1e9, 3) if last else None,
        "recover_output": (proc.stdout + proc.stderr).strip()[-300:],
    }


# --- the bench -------------------------------------------------------------------------------------------
def combine_evil(result: dict) -> None:
    """The forged commands' figures over both runs (lockstep and real time), each run kept."""
    keys = (("lockstep", "evil_commands"), ("realtime", "evil_commands_realtime"))
    runs = {mode: result.pop(key) for mode, key in keys if key in result}
    if not runs:
        return
    r = list(runs.values())
    result["evil_commands"] = {
        "sent": sum(x["sent"] for x in r),
        "states_beyond_limits": sum(x["states_beyond_limits"] for x in r),
        "max_speed_over_limit": max(x["max_speed_over_limit"] for x in r),
        "operator_holds": sum(x["operator_holds"] for x in r),
        **runs,
    }


def machine() -> dict:
    cpu = ""
    with contextlib.suppress(OSError, StopIteration):
        cpu = next(
            ln.split(":", 1)[1].strip()
            for ln in Path("/proc/cpuinfo").read_text().splitlines()
            if ln.startswith("model name")
        )
    return {
        "host": platform.node(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "cpu": cpu,
    }


def commit() -> str:
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()


def uncommitted() -> list[str]:
    """Files of the working tree that differ from the commit (the run used them as they were)."""
    out = subprocess.run(["git", "status", "--porcelain"], cwd=REPO, capture_output=True, text=True).stdout
    return [line[3:] for line in out.splitlines() if line.strip()]


def lockstep_part(tmp: Path, result: dict, rng: random.Random, short: bool = False) -> None:
    up = Up(tmp, "lockstep", lockstep=True, log=tmp / "lockstep.mcap")
    try:
        t = time.monotonic()
        if not up.wait_line(r"stack 'p1 < v': applied", 90):
            raise RuntimeError(f"lockstep system not up; see {up.console}")
        result["startup_s"]["lockstep"] = round(time.monotonic() - t, 1)
        with Monitor(up.endpoint) as mon, open_session(SessionConfig(mode="client", connect=[up.endpoint])) as inj:
            time.sleep(1.0)
            t0 = now_ns()
            time.sleep(2.0)  # how fast lockstep runs undisturbed, to compare with the sections' states per second
            result["lockstep_states_per_s_undisturbed"] = round(len(mon.states_between(t0, now_ns())) / 2.0, 1)
            per_key, queries, evil_s, extra = (100, 50, 3.0, 20) if short else (500, 200, 8.0, 500)
            for name, run in (
                ("malformed", lambda: section_malformed(up, mon, inj, rng, per_key, queries)),
                ("evil_commands", lambda: section_evil(up, mon, inj, evil_s)),
                ("requests", lambda: section_requests(up, mon, inj, extra)),
            ):
                t = time.monotonic()
                result[name] = run()
                result[name]["section_s"] = round(time.monotonic() - t, 1)
                print(f"faults: {name}: {json.dumps(result[name])[:400]}", flush=True)
            if not short:
                result["probe_forged_stamp"] = section_stamp_probe(up, inj)
    finally:
        up.stop()


def realtime_malformed(up: Up, mon: Monitor, result: dict, rng: random.Random, per_key: int, queries: int) -> None:
    """The malformed section against the real-time system, from a session of its own."""
    with open_session(SessionConfig(mode="client", connect=[up.endpoint])) as inj:
        t = time.monotonic()
        result["malformed_realtime"] = section_malformed(up, mon, inj, rng, per_key, queries)
        result["malformed_realtime"]["section_s"] = round(time.monotonic() - t, 1)
    print(f"faults: malformed_realtime: {json.dumps(result['malformed_realtime'])[:400]}", flush=True)


def realtime_part(tmp: Path, result: dict, rng: random.Random, short: bool = False) -> None:
    log = tmp / "realtime.mcap"
    up = Up(tmp, "realtime", lockstep=False, log=log)
    try:
        t = time.monotonic()
        if not up.wait_line(r"stack 'p1 < v': applied", 90):
            raise RuntimeError(f"realtime system not up; see {up.console}")
        result["startup_s"]["realtime"] = round(time.monotonic() - t, 1)
        with Monitor(up.endpoint) as mon:
            time.sleep(2.0)
            # The full run floods last: the recorder's backlog of its several-MB payloads would land in the
            # recorder kill's window.
            if short:
                realtime_malformed(up, mon, result, rng, 100, 50)
            with open_session(SessionConfig(mode="client", connect=[up.endpoint])) as inj:
                t = time.monotonic()
                result["evil_commands_realtime"] = section_evil(up, mon, inj, seconds=3.0 if short else 5.0)
                result["evil_commands_realtime"]["section_s"] = round(time.monotonic() - t, 1)
            print(f"faults: evil_commands_realtime: {json.dumps(result['evil_commands_realtime'])[:400]}", flush=True)
            if short:
                return
            time.sleep(1.0)
            t_window = now_ns()
            kills: dict[str, dict] = {}
            controller_kills = []
            for name in (
                "controller",
                "controller",
                "controller",
                "vision",
                "camera",
                "recorder",
                "router",
                "simulator",
            ):
                t = time.monotonic()
                if name == "recorder":
                    time.sleep(max(0.0, 25.0 - (now_ns() - t_window) / 1e9))  # a window of at least 25 s
                kills[name] = kill_and_watch(up, mon, name)
                if name == "recorder":
                    t_kill = kills[name].get("t_kill_ns", now_ns())
                    published = sum(1 for a in mon.arrivals if t_window <= a <= t_kill)
                    rec = recover_count(log, t_window, t_kill, tmp)
                    n, last = rec.get("recovered_messages", 0), rec.pop("last_recovered_ns", 0)
                    flushed = sum(1 for a in mon.arrivals if t_window <= a <= last)  # up to the last flush
                    result["recorder_kill"] = {
                        "recovered_fraction": round(n / published, 4) if published else None,
                        "published": published,
                        "window_s": round((t_kill - t_window) / 1e9, 2),
                        "published_until_last_recovered": flushed,
                        "fraction_until_last_recovered": round(n / flushed, 4) if flushed else None,
                        **rec,
                    }
                kills[name]["section_s"] = round(time.monotonic() - t, 1)
                print(f"faults: kill {name}: {json.dumps(kills[name])}", flush=True)
                if name == "controller":
                    controller_kills.append(kills.pop(name))
                time.sleep(1.0)
            result["kills"] = {"controller": combine_controller_kills(controller_kills), **kills}
            realtime_malformed(up, mon, result, rng, 200, 100)
    finally:
        up.stop()


FORGED = "forged by the faults bench"


def _secure_session(folder: Path | None, endpoint: str, user: str | None, mode: str = "client") -> zenoh.Session:
    """A session with `user`'s credentials from esb up --secure's folder, or none (user None)."""
    conf: dict[str, Any] = secure.load(folder / user / "zenoh.json5") if folder and user else {"mode": mode}
    conf["connect"] = {"endpoints": [endpoint]}
    return zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))


def unauthorized_part(tmp: Path) -> dict:
    """esb up --secure --lockstep: a session without credentials, and one with vision's credentials forging
    joint commands and states, an operator hold and stack/task requests; `obeyed` counts what took effect."""
    up = Up(tmp, "secure", lockstep=True, log=None, secure=True)
    attempts = 0
    obeyed: dict[str, int] = {}
    try:
        if not up.wait_line(r"stack 'empty': applied", 180):
            raise RuntimeError("esb up --secure did not start its scenario")
        found = [m for _, line in up.lines if (m := re.search(r"credentials in (\S+) \(removed at exit\)", line))]
        if not found:
            raise RuntimeError("esb up --secure did not say where its credentials are")
        folder = Path(found[0].group(1))
        attempts += 1  # no credentials: the router must refuse the session
        try:
            _secure_session(None, up.endpoint, None).close()
            obeyed["unauthenticated_session"] = 1
        except zenoh.ZError:
            obeyed["unauthenticated_session"] = 0
        seen = {"forged": 0, "states": 0}

        def watch(sample: zenoh.Sample) -> None:
            seen["states"] += 1
            seen["forged"] += FORGED.encode() in sample.payload.to_bytes()

        with _secure_session(folder, up.endpoint, "recorder") as watcher:  # a legitimate reader of everything
            watcher.declare_subscriber(topics.JOINT_STATE.key(), watch)
            watcher.declare_subscriber(topics.JOINT_COMMAND.key(), watch)
            with _secure_session(folder, up.endpoint, "vision") as intruder:
                cmd_pub = declare_publisher(intruder, topics.JOINT_COMMAND, topics.JOINT_COMMAND.key())
                state_pub = declare_publisher(intruder, topics.JOINT_STATE, topics.JOINT_STATE.key())
                time.sleep(0.5)
                for k in range(50):
                    cmd_pub.put(
                        pb.JointCommand(
                            velocity=pb.VelocityCommand(u=[3.0] * 7, q_d=[2.6] * 7), state_seq=2**62, reason=FORGED
                        ).SerializeToString()
                    )
                    state_pub.put(
                        pb.JointState(
                            header=pb.Header(seq=10**9 + k, stamp=1e12), position=[0.5] * 7, names=[FORGED] * 7
                        ).SerializeToString()
                    )
                    attempts += 2
                    time.sleep(0.01)
                requests = [
                    (topics.simulator_request_key(), "hold", FORGED),
                    (topics.simulator_request_key(), "rearm", ""),
                    (topics.controller_request_key(), "stack.set", "empty"),
                    (topics.controller_request_key(), "task.remove", "p1"),
                ]
                replies = 0
                for key, command, argument in requests:
                    attempts += 1
                    payload = make_request(command, argument).SerializeToString()
                    replies += sum(1 for r in intruder.get(key, payload=payload, timeout=2.0) if r.ok is not None)
                obeyed["requests_answered"] = replies
            time.sleep(0.5)
        obeyed["forged_messages_delivered"] = seen["forged"]
        legit = seen["states"] - seen["forged"]
        still_running = up.alive() and not up.wait_line(r"reached t=|stopping", 0.1)
        return {
            "attempts": attempts,
            "obeyed": sum(obeyed.values()),
            "by_kind": obeyed,
            "legitimate_messages_seen": legit,
            "system_still_running": still_running,
        }
    finally:
        up.stop()


TARGETS = [
    ("malformed.crashes", "== 0"),
    ("malformed.operator_holds", "== 0"),
    ("malformed_realtime.crashes", "== 0"),
    ("malformed_realtime.operator_holds", "== 0"),
    ("evil_commands.states_beyond_limits", "== 0"),
    ("evil_commands.max_speed_over_limit", "<= 1.0"),
    ("evil_commands.operator_holds", "== 0"),
    ("requests.crashes", "== 0"),
    ("requests.invalid_accepted", "== 0"),
    ("unauthorized.obeyed", "== 0"),
    ("kills.controller.hold_ms", f"<= {CONTROLLER_HOLD_TARGET_MS}"),
    *(
        (f"kills.{s}.recovered", "== True")
        for s in ("controller", "vision", "camera", "recorder", "router", "simulator")
    ),
    ("recorder_kill.recovered_fraction", ">= 0.99"),
]


SHORT_SECTIONS = ("malformed", "malformed_realtime", "evil_commands", "requests")
SHORT_TARGETS = [(path, target) for path, target in TARGETS if path.split(".")[0] in SHORT_SECTIONS]


def check_targets(result: dict, targets: list[tuple[str, str]] = TARGETS) -> dict:
    out = {}
    for path, target in targets:
        value: Any = result
        for part in path.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        op, want = target.split(" ", 1)
        want_v = True if want == "True" else float(want)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            met = None
        else:
            met = {"==": value == want_v, "<=": value <= want_v, ">=": value >= want_v}[op]
        out[path] = {"value": value, "target": target, "met": met}
        print(f"  {path:<40} {value!s:<10} target {target:<8} {'met' if met else 'n/a' if met is None else 'MISSED'}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=REPO / "results" / "faults.json")
    parser.add_argument("--seed", type=int, default=10)
    parser.add_argument("--short", action="store_true", help="the CI run: fewer faults, no kills")
    args = parser.parse_args(argv)
    t_start = time.monotonic()
    result: dict = {
        "commit": commit(),
        "uncommitted_files": uncommitted(),
        "machine": machine(),
        "seed": args.seed,
        "startup_s": {},
        "short": args.short,
    }
    rng = random.Random(args.seed)
    with tempfile.TemporaryDirectory(prefix="esb-faults-") as tmp_name:
        tmp = Path(tmp_name)
        try:
            lockstep_part(tmp, result, rng, args.short)
            realtime_part(tmp, result, rng, args.short)
        except Exception as exc:
            result["error"] = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()
            for console in tmp.glob("esb-up-*.log"):
                result.setdefault("console_tail", {})[console.name] = console.read_text()[-3000:]
            print(f"faults: {result['error']}", file=sys.stderr)
    combine_evil(result)
    if not args.short:
        t = time.monotonic()
        with tempfile.TemporaryDirectory(prefix="esb-faults-secure-") as tmp_name:
            try:
                result["unauthorized"] = unauthorized_part(Path(tmp_name))
            except Exception as exc:
                result["unauthorized"] = {"attempts": 0, "obeyed": None, "error": f"{type(exc).__name__}: {exc}"}
                traceback.print_exc()
        result["unauthorized"]["section_s"] = round(time.monotonic() - t, 1)
    result["total_s"] = round(time.monotonic() - t_start, 1)
    print("faults: figures against their targets:")
    result["targets"] = check_targets(result, SHORT_TARGETS if args.short else TARGETS)
    write_results(args.out, result)
    print(f"faults: wrote {args.out} ({result['total_s']} s)")
    missed = [path for path, t in result["targets"].items() if not t["met"]]
    return 1 if "error" in result or (args.short and missed) else 0


if __name__ == "__main__":
    sys.exit(main())
