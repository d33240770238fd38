"""Realtime camera in its own process, so rendering never holds the simulator's GIL.

Rendering in a thread of the simulator holds the GIL for longer than a 3 ms cycle, so the loop
missed deadlines at the camera rate. Here the simulator only writes the snapshot due every k cycles into a
SnapshotBuffer and one wake byte into a non-blocking pipe; neither ever waits (a full pipe means the
camera is behind anyway). The camera process, started with "spawn" (a fresh interpreter: no forked
Zenoh or GL state), waits on the pipe, renders the newest snapshot (older ones count as skipped) and
publishes image, calibration and transforms over its own Zenoh session with the simulator's keys
and attachments, plus its own status ("camera") and liveliness token. Its counters also go back
through shared memory into the simulator's status. It ends at end-of-file on the pipe: the
simulator closed it, or died (the kernel closes the files of a SIGKILLed process).

When the camera process dies on its own, the simulator starts a new one on the same snapshot buffer and
wake pipe, after a backoff (CameraProcess; esb_runtime.backoff) and says so on stderr and in its status
(camera_restarts, camera_alive, the message); the robot runs on meanwhile. Frame seqs go on where the dead
process stopped.

As with any "spawn" child, a script that builds a SimulatorService must do so under
`if __name__ == "__main__":` (the child imports the main script; `python -m esb_simulator` is fine).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import select
import signal
import sys
import threading
import time
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess

import mujoco
from google.protobuf.message import Message

from esb_robots.arm import Arm
from esb_robots.mujoco_scene import scene_model
from esb_runtime import topics
from esb_runtime.backoff import Backoff, BackoffPolicy, describe_exit
from esb_runtime.realtime import best_effort
from esb_runtime.service import Service, Status
from esb_runtime.session import SessionConfig, declare_publisher
from esb_simulator.camera_stream import CameraStream
from esb_simulator.physics import Snapshot
from esb_simulator.snapshot_buffer import SnapshotBuffer

SERVICE = "camera"
# "seen": how many snapshots the buffer had when the camera process last took one (lockstep waits on it).
COUNTERS = ("frames", "skipped", "errors", "render_ms_mean", "render_ms_max", "ready", "seen")
# The 3 ms loop comes first when both want a core; a late frame only costs latency. A raised nice value
# cut the loop's extra misses (bench/sim_camera.py compares them); pinning to one core did not help.
NICE = 10


class _Child:
    """One camera process and what belongs to it alone; replaced whole (one assignment) on a restart."""

    def __init__(self, process: BaseProcess, counters, started_s: float, base: tuple[float, ...]) -> None:
        self.process = process
        self.counters = counters  # COUNTERS, written by this child only
        self.started_s = started_s  # time.monotonic() of its start
        self.base = base  # frames, skipped, errors of the children before it (the totals go on)
        self.closed = False

    def counter(self, name: str) -> float:
        return self.counters[COUNTERS.index(name)]


class CameraProcess:
    """The simulator's handle on the camera process; same counters as a CameraStream.

    Supervised: a helper thread (normal scheduling, so that a restarted child never inherits the loop's
    SCHED_FIFO) waits on the child's sentinel; when the child dies it says so on stderr, waits the
    backoff (esb_runtime.backoff: 0.5 s doubling to 10 s, reset after 30 s of running; no sixth restart
    within 120 s) and starts a new child on the same SnapshotBuffer and wake pipe. The simulator's loop
    only reads plain attributes (`alive`, `restarts`, `message`) and never waits on any of it."""

    def __init__(
        self,
        robot: str,
        session: SessionConfig,
        width: int,
        height: int,
        nq: int,
        arm: Arm,
        startup_timeout_s: float = 60.0,
        policy: BackoffPolicy | None = None,
        nice: int = NICE,
        lossless: bool = False,
    ) -> None:
        """`nice`: the camera process's nice value (lockstep runs give it 0: there the run waits for its frames);
        `lossless`: its publishers wait on congestion instead of dropping (lockstep, session.declare_publisher)."""
        self._ctx = mp.get_context("spawn")
        self._args = (robot, session, width, height, arm)
        self._nice = nice
        self._lossless = lossless
        self._written = 0  # snapshots submitted
        self.waited_s = 0.0  # wall time submit() spent waiting for the camera to take the previous snapshot
        self._startup_timeout_s = startup_timeout_s
        self._buffer = SnapshotBuffer(self._ctx, nq)
        # One pipe for every child: each gets a copy of the read end; the simulator keeps one too, so that
        # a dead child's end-of-pipe never breaks `submit`. A child still sees end-of-file when the
        # simulator closes (or loses) the write end: a held read end does not keep a pipe open.
        self._wake_reader, self._wake = self._ctx.Pipe(duplex=False)
        os.set_blocking(self._wake.fileno(), False)
        self._backoff = Backoff(policy or BackoffPolicy())
        self._stop = threading.Event()
        self.restarts = 0  # camera processes started again after one died
        self.message = ""  # why the camera is down ("" while it runs)
        self._alive = False
        self._child = self._spawn((0.0, 0.0, 0.0))
        if not self._await_ready(self._child):
            code = self._child.process.exitcode
            self._close_child(self._child)
            self._close_pipe()
            raise RuntimeError(f"the camera process did not start (exit code {code}; its error is printed above)")
        self._alive = True
        self._watcher = threading.Thread(target=self._watch, name="esb-camera-watch", daemon=True)
        self._watcher.start()

    def _spawn(self, base: tuple[float, ...]) -> _Child:
        counters = self._ctx.RawArray("d", len(COUNTERS))
        process = self._ctx.Process(
            target=run,
            name="esb-camera",
            daemon=True,
            args=(
                self._buffer.shared,
                counters,
                self._wake_reader,
                *self._args,
                int(base[0]),
                self._nice,
                self._lossless,
            ),
        )
        process.start()
        return _Child(process, counters, time.monotonic(), base)

    def _await_ready(self, child: _Child) -> bool:
        deadline = time.monotonic() + self._startup_timeout_s
        while not child.counter("ready"):
            if child.process.exitcode is not None or time.monotonic() > deadline or self._stop.is_set():
                return False
            time.sleep(0.02)
        return True

    def _watch(self) -> None:
        """The helper thread: wait for the child's death, then restart it after the backoff."""
        _normal_scheduling()  # this thread only: it must never compete with the loop (nor its children)
        child: _Child | None = self._child
        what, ran_s = "", 0.0
        while not self._stop.is_set():
            if child is not None:
                if not mp_connection.wait([child.process.sentinel], timeout=0.2):
                    continue
                if self._stop.is_set():
                    return
                self._alive = False
                _normal_scheduling()  # raised with the others by the loop's enter_realtime meanwhile
                child.process.join(timeout=1.0)
                what = f"camera process {describe_exit(child.process.exitcode)}"
                ran_s = time.monotonic() - child.started_s
                self._close_child(child)  # reaped, its sentinel closed; buffer and pipe stay for the next one
                # Its totals move into the base, in one assignment (the loop may be reading the counters).
                down = _Child(
                    child.process, self._ctx.RawArray("d", len(COUNTERS)), child.started_s, self._totals(child)
                )
                down.closed = child.closed
                self._child = down
            delay = self._backoff.next_delay(time.monotonic(), ran_s)
            if delay is None:
                p = self._backoff.policy
                line = (
                    f"{what}; not restarted again ({p.max_restarts} restarts within {p.window_s:g} s); "
                    "the simulator runs on without images"
                )
                self.message = f"camera down: {line}"
                print(f"esb_simulator: {line}", file=sys.stderr, flush=True)
                return
            self.restarts += 1
            self.message = f"camera down: {what}; restarting in {delay:g} s (restart {self.restarts})"
            print(
                f"esb_simulator: {what}; restarting in {delay:g} s (restart {self.restarts})",
                file=sys.stderr,
                flush=True,
            )
            if self._stop.wait(delay):
                return
            _normal_scheduling()  # the child inherits this thread's policy: never SCHED_FIFO
            try:
                child = self._spawn(self._child.base)
            except Exception as exc:  # e.g. no more processes: a failure like a death, it goes round again
                child, what, ran_s = None, f"camera process could not be started ({exc})", 0.0
                continue
            self._child = child
            if self._await_ready(child):
                self._alive = True
                self.message = ""
            elif child.process.exitcode is None and not self._stop.is_set():
                child.process.kill()  # not ready in time: counts as a death

    @staticmethod
    def _totals(child: _Child) -> tuple[float, ...]:
        return tuple(b + child.counter(n) for b, n in zip(child.base, ("frames", "skipped", "errors"), strict=True))

    @staticmethod
    def _close_child(child: _Child) -> None:
        """Kill (if need be), reap and release the child's process object; idempotent."""
        if child.closed:
            return
        process = child.process
        if process.exitcode is None:
            process.kill()
            process.join(timeout=2.0)
        with contextlib.suppress(ValueError):  # still running after all: left to multiprocessing's cleanup
            process.close()
            child.closed = True

    def _counter(self, name: str) -> float:
        return self._child.counter(name)

    @property
    def frames(self) -> int:
        child = self._child
        return int(child.base[0] + child.counter("frames"))

    @property
    def skipped(self) -> int:
        child = self._child
        return int(child.base[1] + child.counter("skipped"))

    @property
    def errors(self) -> int:
        child = self._child
        return int(child.base[2] + child.counter("errors"))

    @property
    def render_ms_mean(self) -> float:
        return self._counter("render_ms_mean")  # of the current camera process

    @property
    def render_ms_max(self) -> float:
        return self._counter("render_ms_max")

    @property
    def alive(self) -> bool:
        """The camera process runs and has started (a flag of the helper thread: no system call)."""
        return self._alive

    def submit(self, snapshot: Snapshot, wait_s: float = 0.0) -> None:
        """Hand `snapshot` to the camera process; never blocks unless `wait_s` > 0 (lockstep, where no frame may be
        skipped): then it first waits, up to wait_s of wall time, until the camera process took the previous one."""
        if wait_s > 0 and self._behind():
            start = time.perf_counter()
            while self._behind() and time.perf_counter() - start <= wait_s:  # past it: overwritten, "skipped"
                time.sleep(50e-6)
            self.waited_s += time.perf_counter() - start
        self._written += 1
        self._buffer.write(snapshot)
        with contextlib.suppress(BlockingIOError, BrokenPipeError):  # behind by a full pipe, or down
            os.write(self._wake.fileno(), b"\0")

    def _behind(self) -> bool:
        """The running camera process has not yet taken every snapshot written."""
        return self._alive and self._child.counter("seen") < self._written

    def close(self) -> None:
        self._stop.set()
        self._watcher.join(timeout=5.0)
        child = self._child
        self._wake.close()  # end-of-file: the camera process finishes its frame and exits
        if not child.closed:
            child.process.join(timeout=5.0)
        self._close_child(child)
        self._wake_reader.close()

    def _close_pipe(self) -> None:
        self._wake.close()
        self._wake_reader.close()


def _normal_scheduling() -> None:
    """SCHED_OTHER for the calling thread (pid 0 is the calling thread on Linux); leaving SCHED_FIFO is always
    permitted. Processes started by this thread inherit it."""
    with contextlib.suppress(OSError, AttributeError):
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def run(
    shared_snapshot,
    shared_counters,
    wake: Connection,
    robot: str,
    session: SessionConfig,
    width: int,
    height: int,
    arm: Arm,
    seq_offset: int = 0,
    nice: int = NICE,
    lossless: bool = False,
) -> None:
    """Entry point of the camera process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the simulator ends us
    best_effort(nice)  # never SCHED_FIFO, whatever the simulator runs at
    # No stop handling of its own: it ends with the pipe (and ESB_PARENT_PID names the simulator's parent).
    service = Service.open(SERVICE, robot, session, handle_stop=False)
    if service is None:
        sys.exit(1)
    with service:
        try:
            node = CameraNode(
                SnapshotBuffer.attach(shared_snapshot),
                shared_counters,
                service,
                scene_model(arm),
                width,
                height,
                seq_offset,
                lossless,
            )
        except Exception as exc:  # e.g. no GL
            print(f"esb_simulator camera: cannot start: {exc}", file=sys.stderr)
            sys.exit(1)
        try:
            node.run(wake)
        finally:
            node.close()


class CameraNode:
    """Inside the camera process: newest snapshot in, frames and status out."""

    def __init__(
        self,
        buffer: SnapshotBuffer,
        shared_counters,
        service: Service,
        model: mujoco.MjModel,
        width: int,
        height: int,
        seq_offset: int = 0,
        lossless: bool = False,
    ) -> None:
        """`model`: the simulator's scene (esb_robots.mujoco_scene), rendered from the wrist camera."""
        self._buffer, self._shared = buffer, shared_counters
        # Snapshots written when the last one was taken; a restarted camera process starts from the newest
        # one (those written before it ran are not "skipped").
        got = buffer.read()
        self._seen = got[0] - 1 if got is not None else 0
        self._latest: Snapshot | None = None
        self._status = service.status
        self._pubs = {
            t.name: declare_publisher(service.session, t, t.key(service.robot), lossless=lossless)
            for t in (topics.CAMERA_IMAGE, topics.CAMERA_CALIBRATION, topics.TRANSFORMS)
        }
        self.stream = CameraStream(model, width, height, self._put, seq_offset)
        self.stream.warm_up()  # before "ready": the simulator's first frame renders at the usual speed
        self._share("ready", 1.0)

    def run(self, wake: Connection) -> None:
        """Render what the simulator submits until it closes the pipe."""
        fd = wake.fileno()
        while True:
            readable, _, _ = select.select([fd], [], [], self._status.due_in_s(time.monotonic()))
            if readable:
                if not os.read(fd, 4096):
                    break  # end-of-file: the simulator stopped or died
                self._take()
            self._status.maybe_publish(time.monotonic(), self._status_report)
        self._status.publish(self._status_report())

    def close(self) -> None:
        """Release the renderer; the service closes the Zenoh side."""
        self.stream.close()

    def _take(self) -> None:
        got = self._buffer.read()
        if got is None or got[0] <= self._seen:
            return  # woken for a snapshot already taken (several wake bytes, one read)
        count, snapshot = got
        self.stream.skipped += count - self._seen - 1
        self._seen, self._latest = count, snapshot
        self._share("seen", count)  # taken: the simulator may write the next one
        self.stream.submit(snapshot)
        s = self.stream
        for name, value in (
            ("frames", s.frames),
            ("skipped", s.skipped),
            ("errors", s.errors),
            ("render_ms_mean", s.render_ms_mean),
            ("render_ms_max", s.render_ms_max),
        ):
            self._share(name, value)

    def _share(self, name: str, value: float) -> None:
        self._shared[COUNTERS.index(name)] = value

    def _put(self, topic: topics.Topic, msg: Message, seq: int, stamp: float) -> None:
        self._pubs[topic.name].put(msg.SerializeToString(), attachment=topics.attachment(seq, stamp, time.time_ns()))

    def _status_report(self) -> Status:
        s, latest = self.stream, self._latest
        seq, stamp = (latest.seq, latest.stamp) if latest is not None else (0, 0.0)
        counters = dict(
            dropped_messages=0,
            frames=s.frames,
            skipped=s.skipped,
            errors=s.errors,
            render_ms_mean=s.render_ms_mean,
            render_ms_max=s.render_ms_max,
            state_seq=seq,
        )
        return Status("running", counters=counters, stamp=stamp, seq=seq)
