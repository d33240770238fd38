"""`esb log video FILE -o run.mp4` and `esb log snapshot FILE --at T -o frame.png`: a recorded run replayed in the
arm's MuJoCo scene (esb_tools.logs.render), as H.264 in MP4 (yuv420p, which browsers play) through PyAV, or
as one PNG.

Frame k shows simulation time t_k = from + k * speed / fps, for every t_k up to `to` (default: the log's first and
last joint state): a video of D seconds of simulation at --speed s has floor(D fps / s) + 1 frames.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Iterable
from fractions import Fraction
from pathlib import Path

from esb_runtime.commands import CliError

VIEWS = ("front", "side", "top", "camera", "orbit")  # esb_tools.logs.render draws each
DEFAULT_SIZE = (1280, 720)
DEFAULT_FPS = 30.0
MAX_SIDE = 4096  # [px] of a frame's width or height
MAX_FPS = 240.0
CRF = 20  # libx264's constant rate factor: visually clean at a few MB per minute
# `esb log compare`'s video: two 640x480 halves, at half the frames of a video and twice its pace, as two
# renders a frame cost twice the time (some 0.1 s of CPU each at 1280x720: docs/seeing-the-arm.md)
COMPARE_SIZE = (1280, 480)
COMPARE_FPS = 15.0
COMPARE_SPEED = 2.0
COMPARE_VIDEO = "compare.mp4"


def add_arguments(sub: argparse._SubParsersAction) -> None:
    """The `esb log video` and `esb log snapshot` subcommands."""
    video = sub.add_parser("video", help="MP4 (H.264) of a recorded run replayed in the arm's 3D scene")
    video.add_argument("file", type=Path)
    video.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.mp4")
    video.add_argument("--view", choices=VIEWS, default="front", help="where the scene is seen from (default front)")
    video.add_argument("--fps", type=float, default=DEFAULT_FPS, help=f"frames per second (default {DEFAULT_FPS:g})")
    video.add_argument(
        "--from", dest="start", type=float, metavar="T", help="first simulation time [s] (default: the log's)"
    )
    video.add_argument(
        "--to", dest="end", type=float, metavar="T", help="last simulation time [s] (default: the log's)"
    )
    video.add_argument(
        "--size",
        default=_size_text(DEFAULT_SIZE),
        metavar="WxH",
        help="frame size in pixels, even (default %(default)s)",
    )
    video.add_argument("--speed", type=float, default=1.0, help="seconds of simulation per second of video (default 1)")
    video.set_defaults(func=_video)

    snapshot = sub.add_parser("snapshot", help="one frame of the replay as PNG")
    snapshot.add_argument("file", type=Path)
    snapshot.add_argument("--at", type=float, required=True, metavar="T", help="simulation time [s]")
    snapshot.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.png")
    snapshot.add_argument("--view", choices=VIEWS, default="front")
    snapshot.add_argument(
        "--size", default=_size_text(DEFAULT_SIZE), metavar="WxH", help="frame size (default %(default)s)"
    )
    snapshot.set_defaults(func=_snapshot)


def add_compare_arguments(compare: argparse.ArgumentParser) -> None:
    """`esb log compare`'s video options: the two runs side by side in DIR/compare.mp4."""
    compare.add_argument("--no-video", action="store_true", help=f"no side-by-side video ({COMPARE_VIDEO})")
    compare.add_argument("--view", choices=VIEWS, default="front", help="the video's view (default front)")
    compare.add_argument(
        "--video-size",
        default=_size_text(COMPARE_SIZE),
        metavar="WxH",
        help="the video's frame size, both halves (default %(default)s)",
    )
    compare.add_argument(
        "--video-fps", type=float, default=COMPARE_FPS, help=f"its frames per second (default {COMPARE_FPS:g})"
    )
    compare.add_argument(
        "--video-speed",
        type=float,
        default=COMPARE_SPEED,
        help=f"seconds of simulation per second of video (default {COMPARE_SPEED:g})",
    )


def compare_video_size(args: argparse.Namespace) -> tuple[int, int]:
    """The --video-size of `esb log compare`; CliError for it, --video-fps or --video-speed where they cannot be
    encoded (before any work)."""
    _check_rate(args.video_fps, args.video_speed, "--video-fps", "--video-speed")
    return parse_size(args.video_size, "--video-size")


def compare_video(args: argparse.Namespace, labels: tuple[str, str], size: tuple[int, int]) -> Path | None:
    """Write `esb log compare`'s DIR/compare.mp4; None (and a line on stderr saying why) without PyAV."""
    try:
        import av  # noqa: F401
    except ImportError:
        print(f"esb log compare: no {COMPARE_VIDEO}: the video needs PyAV: pip install 'esb-stack[video]'",
              file=sys.stderr)  # fmt: skip
        return None
    path = args.output / COMPARE_VIDEO
    path.unlink(missing_ok=True)  # a compare into the same folder again replaces its video, as its figures
    write_side_by_side(
        (args.a, args.b),
        (_lettered("A", labels[0]), _lettered("B", labels[1])),
        path,
        view=args.view,
        fps=args.video_fps,
        size=size,
        speed=args.video_speed,
        progress=ProgressBar(command="esb log compare"),
    )
    return path


def _lettered(run: str, label: str) -> str:
    """ "A: label" (compare's labels start so already when the two files have the same name)."""
    return label if label.startswith(f"{run}: ") else f"{run}: {label}"


def parse_size(text: str, option: str = "--size") -> tuple[int, int]:
    """ "1280x720" -> (1280, 720); CliError unless both are even numbers of pixels, 16 to MAX_SIDE."""
    parts = text.lower().split("x")
    try:
        width, height = (int(p) for p in parts) if len(parts) == 2 else (0, 0)
    except ValueError:
        width = height = 0
    if not (16 <= width <= MAX_SIDE and 16 <= height <= MAX_SIDE):
        raise CliError(f"{option} {text!r}: give WIDTHxHEIGHT in pixels, e.g. 1280x720 (each 16 to {MAX_SIDE})")
    if width % 2 or height % 2:
        raise CliError(
            f"{option} {text!r}: H.264 in yuv420p needs an even width and height, "
            f"e.g. {width // 2 * 2}x{height // 2 * 2}"
        )
    return width, height


def frame_times(start: float, end: float, fps: float, speed: float) -> list[float]:
    """The simulation time of each frame: start + k speed / fps up to end."""
    step = speed / fps
    count = math.floor((end - start) / step + 1e-9) + 1
    return [start + k * step for k in range(count)]


def write_video(
    log_path: Path,
    output: Path,
    *,
    view: str = "front",
    fps: float = DEFAULT_FPS,
    start: float | None = None,
    end: float | None = None,
    size: tuple[int, int] = DEFAULT_SIZE,
    speed: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Write the replay of `log_path` to `output` (MP4, H.264 yuv420p); the number of frames written."""
    from esb_tools.logs.render import FrameRequest, ReplayRenderer

    _check_rate(fps, speed)
    replay = _read(log_path)
    first, last = _interval(replay.start, replay.end, start, end)
    times = frame_times(first, last, fps, speed)
    with ReplayRenderer(replay, *size, view) as renderer:
        frames = (renderer.frame(FrameRequest(t, k / max(len(times) - 1, 1))) for k, t in enumerate(times))
        _encode(output, size, fps, len(times), frames, progress)
    return len(times)


def write_side_by_side(
    log_paths: tuple[Path, Path],
    labels: tuple[str, str],
    output: Path,
    *,
    view: str = "front",
    fps: float = COMPARE_FPS,
    size: tuple[int, int] = COMPARE_SIZE,
    speed: float = COMPARE_SPEED,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Two runs side by side in one MP4 (`esb log compare`): run A on the left, run B on the right, each replayed
    as `esb log video` does at the same simulation time t_k = start + k speed / fps, over the span of both logs
    (the earliest first and the latest last joint state; a run that has ended stays at its last state). Each half
    is labelled. The number of frames written."""
    from esb_tools.logs.render import FrameRequest, ReplayRenderer, label

    _check_rate(fps, speed)
    replays = [_read(path) for path in log_paths]
    first, last = min(r.start for r in replays), max(r.end for r in replays)
    times = frame_times(first, last, fps, speed)
    width, height = size
    halves = (width // 2, width - width // 2)
    with (
        ReplayRenderer(replays[0], halves[0], height, view) as left,
        ReplayRenderer(replays[1], halves[1], height, view) as right,
    ):

        def frames():  # -> Iterator[np.ndarray]
            import numpy as np

            for k, t in enumerate(times):
                request = FrameRequest(t, k / max(len(times) - 1, 1))
                pair = []
                for renderer, text in zip((left, right), labels, strict=True):
                    image = renderer.frame(request)
                    label(image, text)
                    pair.append(image)
                joined = np.hstack(pair)
                joined[:, halves[0] - 1 : halves[0] + 1] = 255  # a white line between the runs
                yield joined

        _encode(output, size, fps, len(times), frames(), progress)
    return len(times)


def _check_rate(fps: float, speed: float, fps_option: str = "--fps", speed_option: str = "--speed") -> None:
    if not (0 < fps <= MAX_FPS):
        raise CliError(f"{fps_option} {fps:g}: give a number of frames per second above 0, at most {MAX_FPS:g}")
    if not (speed > 0 and math.isfinite(speed)):
        raise CliError(f"{speed_option} {speed:g}: give a positive factor (2: twice as fast as the run)")


def _read(log_path: Path):  # -> esb_tools.logs.replay.Replay
    from esb_tools.logs.read import open_log
    from esb_tools.logs.replay import read_replay

    with open_log(log_path) as log:
        return read_replay(log)


def _encode(
    output: Path,
    size: tuple[int, int],
    fps: float,
    count: int,
    frames: Iterable,  # of H x W x 3 uint8 RGB arrays
    progress: Callable[[int, int], None] | None,
) -> None:
    """Encode `count` frames into `output` (MP4, H.264 yuv420p at `fps`); no file is left when it fails."""
    import av

    container = _open_output(output)
    try:
        stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
        stream.width, stream.height = size
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": str(CRF), "preset": "veryfast"}
        for k, image in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(image, format="rgb24")
            for packet in stream.encode(frame):
                container.mux(packet)
            if progress is not None:
                progress(k + 1, count)
        for packet in stream.encode():
            container.mux(packet)
    except BaseException:
        container.close()
        output.unlink(missing_ok=True)  # no half-written video
        raise
    container.close()


def write_snapshot(
    log_path: Path, output: Path, at: float, *, view: str = "front", size: tuple[int, int] = DEFAULT_SIZE
) -> None:
    """One frame of the replay at simulation time `at` [s], as PNG."""
    import cv2

    from esb_tools.logs.render import FrameRequest, ReplayRenderer

    if output.suffix.lower() != ".png":
        raise CliError(f"{output}: the snapshot is PNG: name the file *.png")
    if not output.parent.is_dir():
        raise CliError(f"cannot write {output}: {output.parent} is not a folder")
    replay = _read(log_path)
    if not (replay.start - 1e-9 <= at <= replay.end + 1e-9):
        raise CliError(
            f"--at {at:g} s is outside the log: its joint states run from {replay.start:.3f} to {replay.end:.3f} s"
        )
    with ReplayRenderer(replay, *size, view) as renderer:
        image = renderer.frame(FrameRequest(at))
    try:
        ok = cv2.imwrite(str(output), image[..., ::-1])
    except cv2.error as exc:
        raise CliError(f"cannot write {output}: {exc}") from exc
    if not ok:
        raise CliError(f"cannot write {output}")


def _interval(log_start: float, log_end: float, start: float | None, end: float | None) -> tuple[float, float]:
    first = log_start if start is None else start
    last = log_end if end is None else end
    span = f"its joint states run from {log_start:.3f} to {log_end:.3f} s"
    if not (math.isfinite(first) and math.isfinite(last)):
        raise CliError("--from and --to must be numbers of seconds")
    if first > log_end + 1e-9 or last < log_start - 1e-9:
        raise CliError(f"--from {first:g} / --to {last:g} s lie outside the log: {span}")
    if first > last:
        raise CliError(f"--from {first:g} s is after --to {last:g} s")
    return max(first, log_start), min(last, log_end)


def _open_output(output: Path):  # -> av.container.OutputContainer
    import av

    if output.suffix.lower() != ".mp4":
        raise CliError(f"{output}: the video is MP4: name the file *.mp4")
    if not output.parent.is_dir():
        raise CliError(f"cannot write {output}: {output.parent} is not a folder")
    try:
        return av.open(str(output), mode="w", format="mp4")
    except OSError as exc:
        raise CliError(f"cannot write {output}: {exc.strerror or exc}") from exc


def _size_text(size: tuple[int, int]) -> str:
    return f"{size[0]}x{size[1]}"


class ProgressBar:
    """`[#####.....] 50 % frame 120/240` on stderr, redrawn in place on a terminal, every quarter otherwise."""

    def __init__(self, width: int = 30, command: str = "esb log video") -> None:
        self.width, self.tty, self._last, self._quarter = width, sys.stderr.isatty(), 0.0, -1
        self.command = command  # names the command in the lines written off a terminal

    def __call__(self, done: int, total: int) -> None:
        fraction = done / total
        if self.tty:
            now = time.monotonic()
            if now - self._last < 0.2 and done < total:
                return
            self._last = now
            filled = int(self.width * fraction)
            bar = "#" * filled + "." * (self.width - filled)
            end = "\n" if done == total else ""
            print(f"\r[{bar}] {100 * fraction:3.0f} % frame {done}/{total}", end=end, file=sys.stderr, flush=True)
        elif int(4 * fraction) > self._quarter:
            self._quarter = int(4 * fraction)
            print(f"{self.command}: {100 * fraction:3.0f} % (frame {done}/{total})", file=sys.stderr, flush=True)


def _video(args: argparse.Namespace) -> int:
    try:
        import av  # noqa: F401
    except ImportError as exc:
        raise CliError("esb log video needs PyAV: pip install 'esb-stack[video]' (or av)") from exc
    frames = write_video(
        args.file,
        args.output,
        view=args.view,
        fps=args.fps,
        start=args.start,
        end=args.end,
        size=parse_size(args.size),
        speed=args.speed,
        progress=ProgressBar(),
    )
    print(f"{args.output}: {frames} frames, H.264 at {args.fps:g} fps")
    return 0


def _snapshot(args: argparse.Namespace) -> int:
    write_snapshot(args.file, args.output, args.at, view=args.view, size=parse_size(args.size))
    print(args.output)
    return 0
