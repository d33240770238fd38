"""`esb log info --json`: the summary of a log as one JSON object, for scripts.

The figures are those of the text summary (esb_tools.logs.info: topics, cycles, the stack timeline
in log time since the log's first message [s]) plus the stack segments in simulation time
(esb_tools.logs.segments). A value the log cannot give is null; so is every NaN or infinity, so
that the output is strict JSON (``json.loads`` reads it).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from esb_tools.logs.info import CONTROLLER_STATUS, LogInfo, infeasible_count, recorded_model
from esb_tools.logs.segments import SegmentInputs, StackSegment


def _robot(info: LogInfo) -> str | None:
    """The recorder's robot name, else the <robot> of the controller status key esb/<robot>/controller/status."""
    if robot := info.metadata.get("recorder", {}).get("robot"):
        return robot
    for c in info.channels:
        parts = c.topic.split("/")
        if c.schema == CONTROLLER_STATUS and len(parts) > 2 and parts[0] == "esb":
            return parts[1]
    return None


def _mode(segments: list[StackSegment]) -> str | None:
    """The controller's mode over the log: "velocity" or "torque", "mixed" if both, None without statuses."""
    modes = {s.mode for s in segments}
    return modes.pop() if len(modes) == 1 else ("mixed" if modes else None)


def _strict(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, dataclasses as dicts."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = dataclasses.asdict(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    return value


def info_object(info: LogInfo, inputs: SegmentInputs, segments: list[StackSegment]) -> dict[str, Any]:
    """The JSON object of `esb log info --json` (docs/logs.md lists its keys)."""
    obj = {
        "file": str(info.path),
        "robot": _robot(info),
        "model": recorded_model(info),
        "mode": _mode(segments),
        "duration_s": info.duration_s,
        "joints": inputs.joints or None,
        "topics": {
            c.topic: {
                "schema": c.schema or None,
                "count": c.count,
                "payload_bytes": c.payload_bytes,
                "file_bytes": c.file_bytes,
                "rate_hz": c.rate_hz,
                "malformed": c.malformed,
                "largest_gap_s": c.largest_gap_s,
            }
            for c in info.channels
        },
        "cycles": info.cycles,
        "timeline": {
            "segments": info.timeline.segments,
            "transitions": info.timeline.transitions,
            "events": info.timeline.events,
        },
        "infeasible": infeasible_count(info.timeline),  # episodes of a failed QP (the "infeasible" events)
        "safety_tasks": inputs.safety_tasks(),
        "segments": segments,
    }
    return dict(_strict(obj))


def dumps(obj: dict[str, Any]) -> str:
    """Strict JSON (no NaN, no Infinity: _strict has made them null)."""
    return json.dumps(obj, indent=2, allow_nan=False)
