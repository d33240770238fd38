"""`esb record`: writes every sample under esb/** into an MCAP file, payloads unchanged but for the camera's
images, stored compressed by default (esb_runtime.images), and beside them the arm's 3D scene on a channel of
its own (esb_recorder.scene_publisher) and, when asked, the camera as H.264 video (esb_recorder.camera_video).

Threads: the samples wait in a Zenoh FIFO channel (RECEIVE_CAPACITY), filled by Zenoh's own thread without
Python; the writer thread drains it into the file (compressing camera images on the way) and flushes it (chunk
closed + fsync) every 0.2 s; the main thread publishes ServiceStatus twice a second and waits until the service
is asked to stop, then finishes the file (summary and index).

Why no Python callback: a callback runs on Zenoh's receiving thread and needs the GIL for every sample, which
the writer thread holds while it writes; on a loaded machine the receiving thread waited for it often enough
that the router's queue towards the recorder overflowed (real time: samples dropped there) or, in a lockstep
run, whose samples wait rather than drop (esb_runtime.session.declare_publisher), stalled the whole loop for
up to a second. A full channel makes Zenoh wait too, so it holds RECEIVE_CAPACITY samples: seconds of the loop.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import zenoh
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from esb_recorder import camera_video, scene_publisher
from esb_recorder.mcap_sink import McapSink, software_version
from esb_robots.catalog import DEFAULT_MODEL
from esb_runtime import topics
from esb_runtime.images import ImageStorage
from esb_runtime.service import Service, Status
from esb_runtime.session import SessionConfig

SERVICE = "recorder"
IDLE_SLEEP_S = 0.002  # writer thread poll period when the channel is empty
# Samples the channel holds: about 3 s of the lockstep loop's ~3,300 samples a second, and since the camera's
# images are 1 in 35 of them (30 Hz against the 3 ms topics), some 30 MB of raw images at most.
RECEIVE_CAPACITY = 10_000


@dataclass
class RecorderConfig:
    path: Path
    robot: str = topics.DEFAULT_ROBOT
    session: SessionConfig = field(default_factory=SessionConfig.from_network)
    config_json: dict[str, dict] = field(default_factory=dict)  # metadata name -> parsed JSON object
    attachments: list[Path] = field(default_factory=list)
    command_line: list[str] = field(default_factory=list)
    flush_period_s: float = 0.2  # [s]: what a SIGKILL can lose (the chunk being written); a flush is one fsync
    foxglove_port: int | None = None  # also serve the channels live (foxglove_live.LiveView)
    images: ImageStorage = field(default_factory=ImageStorage)  # how camera images are stored
    key_expr: str = "esb/**"
    model: str = DEFAULT_MODEL  # the arm that ran (its robot's model in the system file), for the run metadata
    foxglove_host: str = "127.0.0.1"  # the address the live view binds (0.0.0.0 in a container)
    ee_frame: str | None = None  # the robot's frames in the system file (None: the model's own), for the 3D scene
    camera_frame: str | None = None
    camera_video: bool = False  # also store the camera as H.264 (esb_recorder.camera_video)


class Recorder:
    def __init__(self, config: RecorderConfig) -> None:
        self.config = config
        self.video: camera_video.CameraVideo | None = None
        if config.camera_video:
            camera_video.check_available()  # before the file is made: VideoUnavailableError says how to install PyAV
            self.video = camera_video.CameraVideo(config.robot)
        self.sink = McapSink(config.path)
        self.start_ns = time.time_ns()
        self._stop_writer = threading.Event()
        self._writer_error: BaseException | None = None
        self.live = None
        if config.foxglove_port is not None:
            from esb_recorder.foxglove_live import LiveView  # starts the Rust server only when asked

            self.live = LiveView(config.foxglove_port, config.foxglove_host)
        self.scene = scene_publisher.for_recorder(
            config.model, config.robot, config.attachments, config.ee_frame, config.camera_frame
        )

    # --- writer thread ----------------------------------------------------------------------
    def _write_loop(self, subscriber: zenoh.Subscriber) -> None:
        """Drain the channel into the file until asked to stop and nothing is left."""
        last_flush = time.monotonic()
        try:
            while True:
                sample = subscriber.try_recv()
                if sample is not None:
                    self._write(sample)
                elif self._stop_writer.is_set():
                    break
                else:
                    time.sleep(IDLE_SLEEP_S)
                if time.monotonic() - last_flush >= self.config.flush_period_s:
                    self.sink.flush()
                    last_flush = time.monotonic()
        except BaseException as exc:  # surfaced by run(); the main thread stops the recording
            self._writer_error = exc

    def _write(self, sample: zenoh.Sample) -> None:
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
        self.write(str(sample.key_expr), sample.payload.to_bytes(), attachment)

    def write(self, key: str, payload: bytes, attachment: bytes | None) -> None:
        """Record one sample as published on `key` (the camera's images as ImageStorage stores them)."""
        # the log time is when the writer takes the sample: its arrival, within IDLE_SLEEP_S, while it keeps up
        receive_ns = time.time_ns()
        message = None
        images = self.config.images
        if self.video is not None and topics.topic_for_key(key) is topics.CAMERA_IMAGE:
            video = self.video.encode(payload)  # from the published pixels, before they are compressed
            if video is not None:
                self.sink.write(self.video.key, video, attachment, receive_ns, CompressedVideo)
                if self.live is not None:
                    self.live.log(self.video.key, video, receive_ns, CompressedVideo)
        if images.handles(key):
            stored = images.store(payload)
            if stored is None:  # left out by the image rate
                return
            payload, message = stored, images.message
        self.sink.write(key, payload, attachment, receive_ns, message)
        if self.live is not None:
            self.live.log(key, payload, receive_ns, message)
        if self.scene is not None:
            for update in self.scene.observe(key, payload, attachment, receive_ns):
                self.sink.write(self.scene.key, update, None, receive_ns, SceneUpdate)
                if self.live is not None:
                    self.live.log(self.scene.key, update, receive_ns, SceneUpdate)

    # --- status -------------------------------------------------------------------------------
    def counters(self) -> dict[str, float]:
        counts = self.sink.counts.values()
        return {
            "messages": float(sum(c.messages for c in counts)),
            "bytes": float(sum(c.bytes for c in counts)),
            "unknown_keys": float(len(self.sink.unknown_keys)),
            "images_skipped": float(self.config.images.skipped),
            **({"video_frames": float(self.video.frames)} if self.video is not None else {}),
        }

    def _status(self, state: str) -> Status:
        return Status(state, str(self.config.path), self.counters())

    def begin(self) -> None:
        """Write the run's metadata and attachments (before the first sample; run() does it itself)."""
        self._write_run_metadata()

    def end(self) -> None:
        """Write the recording's summary and finish the file (after the last sample; run() does it itself)."""
        self._write_summary_metadata()
        self.sink.finish()
        if self.video is not None:
            self.video.close()

    def _write_run_metadata(self) -> None:
        self.sink.add_metadata(
            "recorder",
            {
                "software_version": software_version(),
                "command_line": json.dumps(self.config.command_line),
                "start_time": datetime.fromtimestamp(self.start_ns / 1e9, UTC).isoformat(),
                "start_time_ns": str(self.start_ns),
                "robot": self.config.robot,
                "model": self.config.model,
                "key_expr": self.config.key_expr,
                "images": self.config.images.describe(),
                "camera_video": camera_video.describe() if self.video is not None else "off",
            },
        )
        if self.scene is not None:
            self.sink.add_metadata("scene", self.scene.metadata())
        for name, data in self.config.config_json.items():
            self.sink.add_metadata(name, data)
        for path in self.config.attachments:
            self.sink.add_attachment(path, self.start_ns)
        self.sink.flush()

    def _write_summary_metadata(self) -> None:
        end_ns = time.time_ns()
        counters = self.counters()
        self.sink.add_metadata(
            "recording_summary",
            {
                "end_time": datetime.fromtimestamp(end_ns / 1e9, UTC).isoformat(),
                "duration_s": f"{(end_ns - self.start_ns) / 1e9:.3f}",
                "messages": str(int(counters["messages"])),
                "bytes": str(int(counters["bytes"])),
                "unknown_keys": sorted(self.sink.unknown_keys),
                "message_counts": {key: c.messages for key, c in sorted(self.sink.counts.items())},
            },
        )

    def run(self, service: Service) -> dict[str, float]:
        """Record from the session of `service` until it is asked to stop; returns the final counters."""
        self._write_run_metadata()
        subscriber = service.session.declare_subscriber(
            self.config.key_expr, zenoh.handlers.FifoChannel(RECEIVE_CAPACITY)
        )
        # Alive only now: `esb up` plays the scenario once every service is, and the router has the subscription
        # before the token (one link, in order), so the controller's first events (task_added) are recorded.
        service.announce()
        writer = threading.Thread(target=self._write_loop, args=(subscriber,), name="mcap-writer", daemon=True)
        try:
            writer.start()
            while not service.stop.wait(service.status.period_s) and self._writer_error is None:
                service.status.publish(self._status("recording"))
            self._stop_writer.set()  # the writer drains the channel, then ends
            writer.join()
            subscriber.undeclare()
            if self._writer_error is None:
                self._write_summary_metadata()
                self.sink.finish()
            service.status.publish(self._status("stopped"))
        finally:
            self._stop_writer.set()
            if self.live is not None:
                self.live.close()
            if self.video is not None:
                self.video.close()
        if self._writer_error is not None:
            raise RuntimeError(f"writing {self.config.path} failed: {self._writer_error}") from self._writer_error
        return self.counters()


def default_log_path(directory: Path, robot: str) -> Path:
    """directory/esb-<robot>-<local time>.mcap."""
    return directory / f"esb-{robot}-{datetime.now().strftime('%Y%m%d-%H%M%S')}.mcap"
