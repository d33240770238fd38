"""`esb log video` and `esb log snapshot`, run as the `esb` command: a short lockstep run of the whole stack gives a
browser-playable video (H.264, yuv420p, read back with PyAV) with the frames --fps, --from, --to and --speed ask for
and the size --size asks for; the arm's pixels change where its joints move and stay where they are still; a run
of every shipped arm with a camera shows the arm moving, its targets, the overlay and the camera inset with vision's
detection; `esb log compare`'s side-by-side video shows each run in its half; every
shipped arm replays from a log of an earlier version (no scene metadata: the arm from the recorder's "model"); bad
input gets one line saying what is wrong."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from e2e_system import free_port, in_process_env, in_process_up, lockstep_up, play

import esb_robots
from esb_recorder.mcap_sink import McapSink
from esb_robots.catalog import SHIPPED, load_arm, model_names
from esb_runtime import topics
from esb_runtime.msgs import esb_pb2 as pb
from esb_tools.logs.read import LogFile

av = pytest.importorskip("av", reason="esb log video needs the video extra (PyAV)")

pytestmark = [pytest.mark.integration, pytest.mark.slow]
UNTIL = 2.5  # [s] of simulation: still on [0, 0.5) (the empty stack), moving towards p1 after
SIZE = (320, 240)


def esb(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "esb_supervisor", *args], capture_output=True, text=True, timeout=600)


def short_scenario(path: Path, target: tuple[float, float, float] = (0.2, 0.35, 0.6)) -> Path:
    """p1 at `target`, stacked at 0.5 s, played to UNTIL."""
    path.write_text(
        yaml.safe_dump(
            {
                "name": "video_test",
                "model": "iiwa7",
                "tasks": [{"name": "p1", "type": "position", "frame": "ee", "target": list(target), "k": 5.0}],
                "timeline": [{"time": 0, "stack": "empty"}, {"time": 0.5, "stack": "p1"}],
                "until": UNTIL,
            }
        )
    )
    return path


@pytest.fixture(scope="module")
def lockstep_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("video")
    scenario = short_scenario(tmp / "short.yaml")
    log = tmp / "run.mcap"
    result = subprocess.run(
        lockstep_up(scenario, UNTIL, log, f"tcp/127.0.0.1:{free_port()}"), capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return log


def decode(path: Path) -> tuple[list[np.ndarray], av.video.stream.VideoStream]:
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
        return frames, stream


def scene_region(image: np.ndarray) -> np.ndarray:
    """The frame without the overlay (top left), the camera inset (bottom right) and the time line (bottom)."""
    h, w = image.shape[:2]
    mask = np.ones((h, w), bool)
    mask[: int(0.45 * h), : int(0.5 * w)] = False
    mask[int(0.55 * h) :, int(0.6 * w) :] = False
    mask[h - 24 :, :] = False
    return image[mask].astype(int)


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """The fraction of the scene's pixels that changed by more than a little (video compression)."""
    return float(np.mean(np.abs(scene_region(a) - scene_region(b)).max(axis=-1) > 40))


def test_video_of_a_lockstep_run_is_h264_with_the_frames_asked_for(lockstep_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.mp4"
    result = esb("log", "video", str(lockstep_log), "-o", str(out), "--fps", "10", "--size", "320x240",
                 "--from", "0.1", "--to", "2.5", "--speed", "2")  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "frame 13/13" in result.stderr  # the progress bar: floor(2.4 s * 10 fps / 2) + 1 frames
    frames, stream = decode(out)
    assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
    assert (stream.width, stream.height) == SIZE and len(frames) == 13
    assert all(f.shape == (240, 320, 3) for f in frames)
    # t = 0.1 and 0.3 s: the empty stack, the arm still; t = 2.5 s: it has moved towards p1
    assert changed(frames[0], frames[1]) < 0.001
    assert changed(frames[0], frames[-1]) > 0.005


def overlay_pixels(image: np.ndarray) -> tuple[int, int]:
    """In the overlay's corner of a 640x480 frame (above the arm): the white pixels (text) and the coloured ones
    (a stacked task's bar, a transition: orange or green; a task not stacked is grey)."""
    corner = image[:90, :250].astype(int)
    return int((corner.min(axis=-1) > 200).sum()), int((corner.max(axis=-1) - corner.min(axis=-1) > 100).sum())


def test_snapshots_show_the_arm_moving_and_the_overlay(lockstep_log: Path, tmp_path: Path) -> None:
    shots = {}
    for at in ("0.3", "2.5"):
        path = tmp_path / f"at{at}.png"
        result = esb("log", "snapshot", str(lockstep_log), "--at", at, "-o", str(path), "--size", "640x480")
        assert result.returncode == 0, result.stderr
        shots[at] = cv2.imread(str(path))[..., ::-1]
        assert shots[at].shape == (480, 640, 3)
    assert changed(shots["0.3"], shots["2.5"]) > 0.005
    white, coloured = overlay_pixels(shots["0.3"])
    assert white > 100 and coloured == 0  # the time and "stack: empty"; p1 not stacked: a grey bar
    white, coloured = overlay_pixels(shots["2.5"])
    assert white > 100 and coloured > 200  # "stack: p1", its bar (and the transition's) in colour


CAMERA_ARMS = [name for name in SHIPPED if name != "fr3"]  # the FR3 has no camera (no look-at task)
ARM_UNTIL = 1.5  # [s]: its stack p1 < v from 0.2 s on


def target_coloured(image: np.ndarray) -> int:
    """The scene's pixels in the first two targets' colours, blue and pink (esb_runtime.scene_entities.TARGET_COLORS:
    blue well above green), which no arm has (grey, black, white, the iiwa's orange); the overlay and the inset are
    left out."""
    region = scene_region(image)
    return int(((region[:, 2] - region[:, 1] > 50) & (region[:, 2] > 100)).sum())


def inset_box(image: np.ndarray) -> tuple[slice, slice]:
    """Where the camera inset is (esb_tools.logs.render: 30 % of the width, 10 px from the right, 20 from the
    bottom, the 320x240 camera's aspect)."""
    h, w = image.shape[:2]
    width = int(w * 0.3)
    height = int(240 * width / 320)
    x0, y0 = w - width - 10, h - height - 20
    return slice(y0, y0 + height), slice(x0, x0 + width)


@pytest.mark.parametrize("model", CAMERA_ARMS)
def test_a_run_of_every_arm_gives_a_video_of_the_arm_its_targets_and_the_camera(model: str, tmp_path: Path) -> None:
    """The arm's own paper scenario, its first stack change at 0.2 s, run in-process with camera and vision (the
    lockstep run's recording, tests/test_inprocess_identical.py), then `esb log video`: the arm moves towards p1,
    the targets' spheres show, the overlay names the arm and the stack, the camera inset shows the tag circled
    where vision found it."""
    paper = yaml.safe_load(esb_robots.scenario_path(SHIPPED[model].default_scenario).read_text())
    paper["timeline"] = [{"time": 0, "stack": "empty"}, {"time": 0.2, "stack": "p1 < v"}]
    paper["until"] = ARM_UNTIL
    scenario = tmp_path / "short.yaml"
    scenario.write_text(yaml.safe_dump(paper))
    log = tmp_path / f"{model}.mcap"
    play(in_process_up(scenario, ARM_UNTIL, log), in_process_env(), tmp_path / "up.txt")
    out = tmp_path / f"{model}.mp4"
    result = esb("log", "video", str(log), "-o", str(out), "--fps", "4", "--size", "640x480")
    assert result.returncode == 0, result.stderr
    frames, stream = decode(out)
    assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
    assert len(frames) == 7 and frames[0].shape == (480, 640, 3)  # 0 to 1.5 s at 4 fps
    assert changed(frames[0], frames[-1]) > 0.005, f"{model}: the arm does not move towards p1"
    assert min(target_coloured(f) for f in frames) > 30, f"{model}: no target sphere in the scene"
    white, coloured = overlay_pixels(frames[-1])
    assert white > 100 and coloured > 200  # the time, the arm, "stack: p1 < v" and its bars in colour
    rows, cols = inset_box(frames[-1])
    inset = frames[-1][rows, cols].astype(int)
    assert inset.std() > 20, f"{model}: no camera image in the inset"
    green = (inset[..., 1] > 150) & (inset[..., 0] < 120) & (inset[..., 2] < 140)
    assert green.sum() > 20, f"{model}: vision's detection is not circled in the inset"


@pytest.fixture(scope="module")
def other_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same task with its target on the arm's other side (y mirrored), in-process: the arm moves the other way."""
    tmp = tmp_path_factory.mktemp("other")
    log = tmp / "other.mcap"
    play(in_process_up(short_scenario(tmp / "other.yaml", (0.2, -0.35, 0.6)), UNTIL, log), in_process_env(),
         tmp / "up.txt")  # fmt: skip
    return log


def state_span(log: Path) -> tuple[float, float]:
    """The simulation times of the log's first and last joint states [s]."""
    with LogFile(log) as mcap:
        stamps = [m.decoded.header.stamp for m in mcap.messages([topics.JOINT_STATE.key()]) if m.decoded]
    return min(stamps), max(stamps)


def halves(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run A's and run B's half of a side-by-side frame, without the line between them."""
    w = image.shape[1]
    return image[:, : w // 2 - 2], image[:, w // 2 + 2 :]


def test_compare_adds_a_side_by_side_video_of_the_two_runs(lockstep_log: Path, other_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "compare"
    result = esb("log", "compare", str(lockstep_log), str(other_log), "-o", str(out),
                 "--video-size", "640x240", "--video-fps", "4", "--video-speed", "1")  # fmt: skip
    assert result.returncode == 0, result.stderr
    video = out / "compare.mp4"
    assert str(video) in result.stdout and (out / "summary.md").is_file()
    frames, stream = decode(video)
    assert stream.codec_context.name == "h264" and stream.codec_context.pix_fmt == "yuv420p"
    assert (stream.width, stream.height) == (640, 240) and f"frame {len(frames)}/{len(frames)}" in result.stderr
    # the span of both runs (the earliest first and the latest last state) at 4 fps: about 0 to 2.5 s, but a loaded
    # machine's lockstep run records states past its --until while esb up stops it (9.8 s once, in CI)
    (start_a, end_a), (start_b, end_b) = state_span(lockstep_log), state_span(other_log)
    start, end = min(start_a, start_b), max(end_a, end_b)
    assert end >= UNTIL - 0.01 and len(frames) == math.floor((end - start) / 0.25 + 1e-9) + 1, (start, end)
    first_a, first_b = halves(frames[0])
    last_a, last_b = halves(frames[-1])
    assert changed(first_a, last_a) > 0.005 and changed(first_b, last_b) > 0.005  # each arm moves
    # each half is its own run: the last frame's halves are the snapshots of A and of B at that time
    at = str(start + (len(frames) - 1) * 0.25)
    shots = []
    for log in (lockstep_log, other_log):
        shot = tmp_path / f"{log.stem}.png"
        result = esb("log", "snapshot", str(log), "--at", at, "-o", str(shot), "--size", "320x240")
        assert result.returncode == 0, result.stderr
        shots.append(cv2.imread(str(shot))[..., ::-1])
    for half, (own, other) in ((last_a, (0, 1)), (last_b, (1, 0))):
        cut = slice(0, 318) if half is last_a else slice(2, 320)  # halves()'s columns
        mine, theirs = shots[own][:, cut], shots[other][:, cut]
        same, crossed = changed(half[:-40], mine[:-40]), changed(half[:-40], theirs[:-40])  # above the label
        assert same < 0.005 < crossed, (same, crossed)
        label = (slice(-40, -14), slice(5, 120))  # bottom left, above the time line: in the video, not the snapshot
        assert np.mean(np.abs(half[label].astype(int) - mine[label]).max(axis=-1) > 40) > 0.05
    assert frames[0][:, 319:321].min() > 200  # the line between the runs

    result = esb("log", "compare", str(lockstep_log), str(other_log), "-o", str(tmp_path / "plain"), "--no-video")
    assert result.returncode == 0 and not (tmp_path / "plain" / "compare.mp4").exists()
    result = esb("log", "compare", str(lockstep_log), str(other_log), "-o", str(tmp_path / "odd"),
                 "--video-size", "641x240")  # fmt: skip
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "--video-size '641x240'" in result.stderr
    assert not (tmp_path / "odd").exists()  # refused before anything is written
    result = esb("log", "compare", str(lockstep_log), str(other_log), "-o", str(tmp_path / "slow"),
                 "--video-speed", "0")  # fmt: skip
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "--video-speed 0" in result.stderr
    assert not (tmp_path / "slow").exists()


def write_old_log(
    path: Path, model: str | None, joints: tuple[str, ...], q0: np.ndarray, scene: dict[str, str] | None = None
) -> None:
    """A log as an earlier recorder wrote it (no scene channel or metadata, unless `scene` is given): the arm still
    at q0 until 1 s, then its first two joints turned by 0.5 rad."""
    sink = McapSink(path)
    sink.add_metadata("recorder", {"robot": "iiwa"} | ({"model": model} if model else {}))
    if scene is not None:
        sink.add_metadata("scene", scene)
    for seq in range(1, 201):
        t = seq * 0.01
        q = q0 + (np.r_[0.5, 0.5, np.zeros(len(q0) - 2)] if t >= 1.0 else 0.0)
        msg = pb.JointState(names=joints, position=q.tolist())
        msg.header.seq, msg.header.stamp = seq, t
        ns = 1_700_000_000_000_000_000 + seq * 10_000_000
        sink.write(topics.JOINT_STATE.key("iiwa"), msg.SerializeToString(), topics.attachment(seq, t, ns), ns)
    sink.finish()


@pytest.mark.parametrize("model", [*model_names(), None])
def test_every_arm_replays_from_a_log_of_an_earlier_version(model: str | None, tmp_path: Path) -> None:
    arm = load_arm(model or "iiwa7")  # a log without the model is the iiwa 7's, the only arm there was
    log = tmp_path / "old.mcap"
    write_old_log(log, model, arm.joint_names, arm.q0)
    out = tmp_path / "old.mp4"
    result = esb("log", "video", str(log), "-o", str(out), "--fps", "1", "--from", "0.5", "--to", "1.5",
                 "--size", "320x240", "--view", "side")  # fmt: skip
    assert result.returncode == 0, result.stderr
    frames, _ = decode(out)
    assert len(frames) == 2
    assert changed(frames[0], frames[1]) > 0.005, f"{arm.name}: the arm's turn does not show"


def test_a_users_urdf_replays_from_the_scene_metadata(tmp_path: Path) -> None:
    urdf = tmp_path / "my_arm" / "my_arm.urdf"  # a copy of the UR5's, as tests/test_e2e_arms.py brings one
    urdf.parent.mkdir()
    urdf.write_text(load_arm("ur5").description.read_text())
    arm = load_arm(urdf, "tool0", "tool0")
    log = tmp_path / "own.mcap"
    write_old_log(log, str(urdf), arm.joint_names, load_arm("ur5").q0,
                  {"model": str(urdf), "ee_frame": "tool0", "camera_frame": "tool0"})  # fmt: skip
    out = tmp_path / "own.png"
    result = esb("log", "snapshot", str(log), "--at", "1.5", "-o", str(out), "--size", "320x240")
    assert result.returncode == 0, result.stderr
    assert cv2.imread(str(out)).shape == (240, 320, 3)
    urdf.unlink()  # the description is gone: one line saying so
    result = esb("log", "snapshot", str(log), "--at", "1.5", "-o", str(out), "--size", "320x240")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "cannot be loaded" in result.stderr


def test_bad_input_gets_one_line_errors(lockstep_log: Path, tmp_path: Path) -> None:
    no_states = tmp_path / "no_states.mcap"
    sink = McapSink(no_states)
    status = pb.ServiceStatus(service="recorder", state="recording")
    sink.write(topics.service_status_key("recorder"), status.SerializeToString(), None, 1)
    sink.finish()
    cases = {
        "no such file": ("log", "video", str(tmp_path / "missing.mcap"), "-o", str(tmp_path / "a.mp4")),
        "outside the log": ("log", "snapshot", str(lockstep_log), "--at", "50", "-o", str(tmp_path / "a.png")),
        "no joint states": ("log", "snapshot", str(no_states), "--at", "0", "-o", str(tmp_path / "b.png")),
        "even width and height": (
            "log",
            "video",
            str(lockstep_log),
            "-o",
            str(tmp_path / "c.mp4"),
            "--size",
            "321x240",
        ),
        "name the file *.mp4": ("log", "video", str(lockstep_log), "-o", str(tmp_path / "d.avi")),
        "lie outside the log": ("log", "video", str(lockstep_log), "-o", str(tmp_path / "e.mp4"), "--from", "99"),
    }
    for expected, args in cases.items():
        result = esb(*args)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1 and expected in lines[0], (expected, result.stderr)
        assert lines[0].startswith("esb: error: ")
    assert not list(tmp_path.glob("*.mp4")) and not list(tmp_path.glob("*.png"))  # nothing half-written
