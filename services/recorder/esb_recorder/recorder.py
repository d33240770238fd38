"""`esb record`: writes every sample under esb/** into an MCAP file, payloads unchanged but for the camera's
images, stored compressed by default (esb_recorder.images).

Threads: the Zenoh callback only enqueues; the writer thread drains the queue into the file (compressing
camera images on the way) and flushes it (chunk closed + fsync) every 0.2 s; the main thread publishes
ServiceStatus twice a second and waits until the service is asked to stop, then finishes the file (summary and index).
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import zenoh

from esb_recorder.images import ImageStorage
from esb_recorder.ingest_queue import IngestQueue, Received
from esb_recorder.mcap_sink import McapSink, software_version
from esb_runtime import topics
from esb_runtime.service import Service, Status
from esb_runtime.session import SessionConfig

SERVICE = "recorder"
IDLE_SLEEP_S = 0.002  # writer thread poll period when the queue is empty


@dataclass
class RecorderConfig:
    path: Path
    robot: str = topics.DEFAULT_ROBOT
    session: SessionConfig = field(default_factory=SessionConfig.from_env)
    config_json: dict[str, dict] = field(default_factory=dict)  # metadata name -> parsed JSON object
    attachments: list[Path] = field(default_factory=list)
    command_line: list[str] = field(default_factory=list)
    flush_period_s: float = 0.2  # [s]: what a SIGKILL can lose (the chunk being written); a flush is one fsync
    foxglove_port: int | None = None  # also serve the channels live (foxglove_live.LiveView)
    images: ImageStorage = field(default_factory=ImageStorage)  # how camera images are stored
    key_expr: str = "esb/**"


class Recorder:
    def __init__(self, config: RecorderConfig) -> None:
        self.config = config
        self.queue = IngestQueue()
        self.sink = McapSink(config.path)
        self.start_ns = time.time_ns()
        self._stop_writer = threading.Event()
        self._writer_error: BaseException | None = None
        self.live = None
        if config.foxglove_port is not None:
            from esb_recorder.foxglove_live import LiveView  # starts the Rust server only when asked

            self.live = LiveView(config.foxglove_port)

    # --- Zenoh callback: copy out and enqueue, nothing else -------------------------------
    def on_sample(self, sample: zenoh.Sample) -> None:
        receive_ns = time.time_ns()
        attachment = sample.attachment
        self.queue.offer(
            Received(
                str(sample.key_expr),
                sample.payload.to_bytes(),
                attachment.to_bytes() if attachment is not None else None,
                receive_ns,
            )
        )

    # --- writer thread ----------------------------------------------------------------------
    def _write_loop(self) -> None:
        last_flush = time.monotonic()
        try:
            while True:
                item = self.queue.take()
                if item is not None:
                    self._write(item)
                elif self._stop_writer.is_set():
                    break
                else:
                    time.sleep(IDLE_SLEEP_S)
                if time.monotonic() - last_flush >= self.config.flush_period_s:
                    self.sink.flush()
                    last_flush = time.monotonic()
        except BaseException as exc:  # surfaced by run(); the main thread stops the recording
            self._writer_error = exc

    def _write(self, item: Received) -> None:
        payload, message = item.payload, None
        images = self.config.images
        if images.handles(item.key):
            stored = images.store(item.payload)
            if stored is None:  # left out by the image rate
                return
            payload, message = stored, images.message
        self.sink.write(item.key, payload, item.attachment, item.receive_ns, message)
        if self.live is not None:
            self.live.log(item.key, payload, item.receive_ns, message)

    # --- status -------------------------------------------------------------------------------
    def counters(self) -> dict[str, float]:
        counts = self.sink.counts.values()
        return {
            "messages": float(sum(c.messages for c in counts)),
            "bytes": float(sum(c.bytes for c in counts)),
            "dropped_messages": float(self.queue.dropped),
            "unknown_keys": float(len(self.sink.unknown_keys)),
            "queued": float(len(self.queue)),
            "images_skipped": float(self.config.images.skipped),
        }

    def _status(self, state: str) -> Status:
        return Status(state, str(self.config.path), self.counters())

    def _write_run_metadata(self) -> None:
        self.sink.add_metadata(
            "recorder",
            {
                "software_version": software_version(),
                "command_line": json.dumps(self.config.command_line),
                "start_time": datetime.fromtimestamp(self.start_ns / 1e9, UTC).isoformat(),
                "start_time_ns": str(self.start_ns),
                "robot": self.config.robot,
                "key_expr": self.config.key_expr,
                "images": self.config.images.describe(),
            },
        )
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
                "dropped_messages": str(self.queue.dropped),
                "unknown_keys": sorted(self.sink.unknown_keys),
                "message_counts": {key: c.messages for key, c in sorted(self.sink.counts.items())},
            },
        )

    def run(self, service: Service) -> dict[str, float]:
        """Record from the session of `service` until it is asked to stop; returns the final counters."""
        self._write_run_metadata()
        writer = threading.Thread(target=self._write_loop, name="mcap-writer", daemon=True)
        try:
            writer.start()
            subscriber = service.session.declare_subscriber(self.config.key_expr, self.on_sample)
            while not service.stop.wait(service.status.period_s) and self._writer_error is None:
                service.status.publish(self._status("recording"))
            subscriber.undeclare()  # nothing more enqueued: the writer can drain the queue and end
            self._stop_writer.set()
            writer.join()
            if self._writer_error is None:
                self._write_summary_metadata()
                self.sink.finish()
            service.status.publish(self._status("stopped"))
        finally:
            self._stop_writer.set()
            if self.live is not None:
                self.live.close()
        if self._writer_error is not None:
            raise RuntimeError(f"writing {self.config.path} failed: {self._writer_error}") from self._writer_error
        return self.counters()


def default_log_path(directory: Path, robot: str) -> Path:
    """directory/esb-<robot>-<local time>.mcap."""
    return directory / f"esb-{robot}-{datetime.now().strftime('%Y%m%d-%H%M%S')}.mcap"
