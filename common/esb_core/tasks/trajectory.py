"""Targets of tasks: constant, or time-varying (giving the dh/dt term of a CBF)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from esb_core.tasks.spec import TaskSpecError, check_number, check_vector, short

T = TypeVar("T")


@dataclass
class Trajectory:
    """p(t) = start + velocity t + amplitude sin(2 pi f t + phase)."""

    start: np.ndarray
    velocity: np.ndarray
    amplitude: np.ndarray
    frequency_hz: float = 0.0
    phase: float = 0.0
    kind: str = "constant"

    @property
    def size(self) -> int:
        """Entries of p (2 or 3 for a point, 1 for a coordinate)."""
        return self.start.size

    def __post_init__(self) -> None:
        self._zero = np.zeros_like(self.start)

    def value(self, t: float) -> np.ndarray:
        """p(t) [m]."""
        if self.kind == "constant":  # the common case, on the 3 ms path
            return self.start
        w = 2 * np.pi * self.frequency_hz
        return self.start + self.velocity * t + self.amplitude * np.sin(w * t + self.phase)

    def rate(self, t: float) -> np.ndarray:
        """dp/dt at t [m/s]: the dh/dt term of a task."""
        if self.kind == "constant":
            return self._zero
        w = 2 * np.pi * self.frequency_hz
        return self.velocity + self.amplitude * w * np.cos(w * t + self.phase)

    def acceleration(self, t: float) -> np.ndarray:
        """d2p/dt2 at t [m/s^2] (torque mode's drift)."""
        if self.kind == "constant":
            return self._zero
        w = 2 * np.pi * self.frequency_hz
        return -self.amplitude * w * w * np.sin(w * t + self.phase)

    def to_spec(self) -> Any:
        """The description trajectory_from_spec reads back."""
        if self.kind == "constant":
            return self.start.tolist() if self.size > 1 else float(self.start[0])
        if self.kind == "linear":
            return {"type": "linear", "start": self.start.tolist(), "velocity": self.velocity.tolist()}
        return {
            "type": "sine",
            "center": self.start.tolist(),
            "amplitude": self.amplitude.tolist(),
            "frequency_hz": self.frequency_hz,
            "phase": self.phase,
        }


_KEYS = {"linear": {"type", "start", "velocity"}, "sine": {"type", "center", "amplitude", "frequency_hz", "phase"}}


def trajectory_from_spec(value: Any, task: str, size: int | None = None) -> Trajectory:
    """trajectory_from_value, its error at `target` of task."""
    try:
        return trajectory_from_value(value, size)
    except TaskSpecError as exc:
        raise exc.at("target").of(task) from None


def trajectory_from_value(value: Any, size: int | None = None) -> Trajectory:
    """A Trajectory (as it is), a list/number (constant), {type: linear, start, velocity} or {type: sine,
    center, amplitude, frequency_hz, phase}; size: the number of entries it must have. TaskSpecError (with
    the path inside the value) for anything else (booleans are not numbers)."""
    if isinstance(value, Trajectory):
        if size is not None and value.size != size:
            raise TaskSpecError(f"must have {size} entries, got {value.size}")
        return value
    if isinstance(value, dict):
        kind = value.get("type")
        if not isinstance(kind, str) or kind not in _KEYS:
            raise TaskSpecError(f"must be 'linear' or 'sine', got {short(kind)}", ("type",))
        unknown = sorted(map(str, set(value) - _KEYS[kind]))
        if unknown:
            raise TaskSpecError(f"unknown key(s) of a {kind} target: {', '.join(unknown)}", (unknown[0],))
        if kind == "linear":
            start = _at("start", check_vector, value.get("start"), size)
            vel = _at("velocity", check_vector, value.get("velocity"), start.size)
            return Trajectory(start, vel, np.zeros_like(start), kind="linear")
        center = _at("center", check_vector, value.get("center"), size)
        amp = _at("amplitude", check_vector, value.get("amplitude"), center.size)
        freq = _at("frequency_hz", check_number, value.get("frequency_hz", 0.1))
        phase = _at("phase", check_number, value.get("phase", 0.0))
        return Trajectory(center, np.zeros_like(center), amp, freq, phase, "sine")
    start = check_vector(value, size)
    return Trajectory(start, np.zeros_like(start), np.zeros_like(start))


def _at(key: str, check: Callable[..., T], value: Any, *args: Any) -> T:
    try:
        return check(value, *args)
    except TaskSpecError as exc:
        raise exc.at(key) from None
