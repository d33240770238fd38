"""Realtime simulator with its camera process, over Zenoh: frames arrive, the camera process ends with it, and a
killed camera process is started again while the robot runs on."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from itertools import pairwise
from pathlib import Path

import pytest
import zenoh

from esb_robots.catalog import load_arm
from esb_runtime import topics
from esb_runtime.session import SessionConfig, open_session
from esb_runtime.topics import CYCLE_S

pytestmark = pytest.mark.integration

PORT = 17895
ROUTER = f"tcp/127.0.0.1:{PORT}"
CAMERA_HZ = 30.0  # every 11 cycles
SIZE = (160, 120)


def camera_children(pid: int) -> list[int]:
    """Live (non-zombie) spawned children of pid: the camera process (not multiprocessing's resource tracker)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat[1]) == pid and stat[0] != "Z" and b"spawn_main" in cmdline:
            found.append(int(entry.name))
    return found


def gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def start_simulator(*flags: str) -> subprocess.Popen:
    env = dict(os.environ)
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "esb_simulator",
            "--connect",
            ROUTER,
            "--robot",
            "iiwa",
            "--camera-hz",
            str(CAMERA_HZ),
            "--camera-size",
            f"{SIZE[0]}x{SIZE[1]}",
            *flags,
        ],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for(sub: zenoh.Subscriber, count: int, timeout: float) -> list[zenoh.Sample]:
    samples: list[zenoh.Sample] = []
    deadline = time.monotonic() + timeout
    while len(samples) < count and time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is None:
            time.sleep(0.005)
        else:
            samples.append(sample)
    return samples


@pytest.fixture
def router():
    session = open_session(SessionConfig(mode="router", listen=[ROUTER], connect=[]))
    yield session
    session.close()


def test_camera_process_publishes_frames_and_dies_with_a_killed_simulator(router):
    images = router.declare_subscriber(topics.CAMERA_IMAGE.key(), zenoh.handlers.FifoChannel(256))
    calibrations = router.declare_subscriber(topics.CAMERA_CALIBRATION.key(), zenoh.handlers.FifoChannel(16))
    camera_status = router.declare_subscriber(topics.service_status_key("camera"), zenoh.handlers.FifoChannel(64))
    proc = start_simulator()
    try:
        frames = wait_for(images, 10, timeout=30.0)
        assert len(frames) == 10, f"{len(frames)} camera images in 30 s; simulator stderr: {proc.poll()}"
        metas = [topics.parse_attachment(s.attachment.to_bytes()) for s in frames]
        seqs, stamps = [m[0] for m in metas], [m[1] for m in metas]
        assert seqs == list(range(seqs[0], seqs[0] + 10)), seqs  # one seq per frame: no gaps on loopback
        period = round(1.0 / (CAMERA_HZ * CYCLE_S)) * CYCLE_S  # frames on the k-cycle grid of sim time
        assert all(abs((b - a) / period - round((b - a) / period)) < 1e-6 and b > a for a, b in pairwise(stamps))
        image = topics.decode(topics.CAMERA_IMAGE, frames[-1].payload.to_bytes())
        assert (image.width, image.height, image.encoding) == (*SIZE, "rgb8")
        assert len(image.data) == SIZE[0] * SIZE[1] * 3
        assert abs(image.timestamp.ToNanoseconds() * 1e-9 - stamps[-1]) < 1e-6
        assert wait_for(calibrations, 1, timeout=5.0), "no camera calibration"
        statuses = wait_for(camera_status, 2, timeout=5.0)  # the first may predate the first frame
        assert statuses, "no status from the camera process"
        assert topics.decode(topics.SERVICE_STATUS, statuses[-1].payload.to_bytes()).counters["frames"] > 0

        children = camera_children(proc.pid)
        assert len(children) == 1, children
        proc.kill()
        proc.wait(timeout=5)
        deadline = time.monotonic() + 10.0
        while not gone(children[0]) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert gone(children[0]), "the camera process outlived the SIGKILLed simulator"
        while images.try_recv() is not None:  # frames already on their way
            pass
        time.sleep(0.5)
        assert images.try_recv() is None, "images still published after the simulator was killed"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_simulator_stops_its_camera_process_when_it_ends(router):
    sim_status = router.declare_subscriber(topics.service_status_key("simulator"), zenoh.handlers.FifoChannel(64))
    proc = start_simulator("--until", "1.5")
    try:
        children: list[int] = []
        deadline = time.monotonic() + 30.0
        while not children and proc.poll() is None and time.monotonic() < deadline:
            children = camera_children(proc.pid)
            time.sleep(0.05)
        assert children, "no camera process"
        assert proc.wait(timeout=30) == 0, proc.stderr.read()
        assert gone(children[0])
        last = None
        while (sample := sim_status.try_recv()) is not None:
            last = topics.decode(topics.SERVICE_STATUS, sample.payload.to_bytes())
        assert last is not None and last.counters["camera_frames"] > 0 and last.counters["camera_alive"] == 1.0
        assert last.counters["camera_render_ms_mean"] > 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def recv_all(sub: zenoh.Subscriber) -> list[zenoh.Sample]:
    out = []
    while (sample := sub.try_recv()) is not None:
        out.append(sample)
    return out


@pytest.mark.slow
def test_a_killed_camera_process_is_restarted_and_the_robot_runs_on(router):
    images = router.declare_subscriber(topics.CAMERA_IMAGE.key(), zenoh.handlers.FifoChannel(1024))
    sim_status = router.declare_subscriber(topics.service_status_key("simulator"), zenoh.handlers.FifoChannel(256))
    state_arrivals: list[float] = []  # time.monotonic() of each joint state, from Zenoh's callback thread
    states = router.declare_subscriber(
        topics.JOINT_STATE.key(), lambda _sample: state_arrivals.append(time.monotonic())
    )
    proc = start_simulator()
    try:
        before = wait_for(images, 10, timeout=30.0)
        assert len(before) == 10, f"{len(before)} camera images in 30 s"
        children = camera_children(proc.pid)
        assert len(children) == 1, children
        assert state_arrivals, "no joint state"

        recv_all(sim_status)
        killed_at = time.monotonic()
        os.kill(children[0], signal.SIGKILL)
        time.sleep(0.3)  # frames on their way from the killed process arrive; a restart waits 0.5 s
        last_seq = max(new_seq(s) for s in before + recv_all(images))
        new: zenoh.Sample | None = None
        deadline = killed_at + 15.0
        while new is None and time.monotonic() < deadline:
            new = images.try_recv()
            if new is None:
                time.sleep(0.002)
        back_at = time.monotonic()
        assert new is not None, "no camera image within 15 s of the camera process's SIGKILL"
        assert new_seq(new) == last_seq + 1, (last_seq, new_seq(new))  # the frame seqs go on
        print(f"\ncamera SIGKILL -> first image of the restarted camera process: {back_at - killed_at:.2f} s")
        assert gone(children[0])
        restarted = camera_children(proc.pid)
        assert len(restarted) == 1 and restarted != children, (children, restarted)
        assert len(wait_for(images, 10, timeout=5.0)) == 10, "the restarted camera stopped again"

        time.sleep(0.6)  # one more simulator status, published after the frames came back
        reports = [topics.decode(topics.SERVICE_STATUS, s.payload.to_bytes()) for s in recv_all(sim_status)]
        assert reports, "no simulator status"
        last = reports[-1]
        assert last.counters["camera_restarts"] == 1, dict(last.counters)
        assert last.counters["camera_alive"] == 1.0 and "camera down" not in last.message, last
        down = [r for r in reports if r.counters["camera_alive"] == 0.0]
        assert down, "no status reported the camera down meanwhile"
        assert all("camera down" in r.message and "restarting in 0.5 s (restart 1)" in r.message for r in down), down
        assert len({r.state for r in reports}) == 1, [r.state for r in reports]  # not the camera's business
        assert last.counters["camera_frames"] >= new_seq(new) - 1  # the totals go on across the restart

        window = [t for t in state_arrivals if killed_at - 0.5 <= t <= back_at + 0.5]
        gaps = [b - a for a, b in pairwise(window)]
        assert window and window[0] < killed_at and window[-1] > back_at, "joint states stopped"
        assert max(gaps) < 0.25, f"joint states paused {max(gaps) * 1e3:.0f} ms while the camera restarted"
        print(
            f"joint states meanwhile: {len(window)} in {window[-1] - window[0]:.2f} s, "
            f"largest gap {max(gaps) * 1e3:.1f} ms"
        )
    finally:
        states.undeclare()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    stderr = proc.stderr.read()
    assert "esb_simulator: camera process exited (signal 9); restarting in 0.5 s (restart 1)" in stderr, stderr
    assert proc.returncode == 0, stderr


def new_seq(sample: zenoh.Sample) -> int:
    return topics.parse_attachment(sample.attachment.to_bytes())[0]


@pytest.mark.slow
def test_camera_process_gives_up_after_its_restarts_and_says_so(router):
    from esb_runtime.backoff import BackoffPolicy
    from esb_simulator.camera_process import CameraProcess

    policy = BackoffPolicy(initial_delay_s=0.1, max_restarts=1)
    cam = CameraProcess("iiwa", SessionConfig(connect=[ROUTER]), *SIZE, nq=7, arm=load_arm(), policy=policy)
    try:
        assert cam.alive and cam.restarts == 0 and cam.message == ""
        first = cam._child.process.pid
        os.kill(first, signal.SIGKILL)
        deadline = time.monotonic() + 30.0
        while not (cam.alive and cam.restarts == 1) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert cam.alive and cam.restarts == 1 and cam.message == "", cam.message
        second = cam._child.process.pid
        assert second != first and gone(first)
        os.kill(second, signal.SIGKILL)
        deadline = time.monotonic() + 10.0
        while "not restarted" not in cam.message and time.monotonic() < deadline:
            time.sleep(0.02)
        assert cam.message == (
            "camera down: camera process exited (signal 9); not restarted again (1 restarts "
            "within 120 s); the simulator runs on without images"
        ), cam.message
        assert not cam.alive and cam.restarts == 1 and gone(second)
        assert not camera_children(os.getpid())
    finally:
        cam.close()
