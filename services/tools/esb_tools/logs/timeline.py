"""The stack timeline of a log: which stack was active when, and its transitions.

Built from ControllerStatus (stack, previous_stack, transition_progress every cycle); the applied
changes reported by ControllerEvent are listed beside it.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class StatusSample:
    t: float  # since the start of the log [s]
    stack: str
    previous_stack: str
    progress: float


@dataclass(frozen=True)
class Segment:
    stack: str
    start_s: float
    end_s: float


@dataclass(frozen=True)
class Transition:
    previous_stack: str
    stack: str
    start_s: float
    duration_s: float | None  # None when the log ends mid-transition


@dataclass(frozen=True)
class Event:
    t: float
    kind: str
    stack: str
    previous_stack: str
    detail: str


@dataclass
class StackTimeline:
    segments: list[Segment] = field(default_factory=list)
    transitions: list[Transition] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)


def stack_timeline(statuses: list[StatusSample], events: list[Event]) -> StackTimeline:
    timeline = StackTimeline(events=sorted(events, key=lambda e: e.t))
    start: StatusSample | None = None  # first sample of the current segment
    transition: StatusSample | None = None  # first sample of the running transition
    last: StatusSample | None = None
    for s in statuses:
        if start is None or s.stack != start.stack:
            if start is not None and last is not None:
                timeline.segments.append(Segment(start.stack, start.t, s.t))
            start = s
        in_transition = s.progress < 1.0
        if in_transition and transition is None:
            transition = s
        elif not in_transition and transition is not None:
            timeline.transitions.append(
                Transition(transition.previous_stack, transition.stack, transition.t, s.t - transition.t)
            )
            transition = None
        last = s
    if start is not None and last is not None:
        timeline.segments.append(Segment(start.stack, start.t, last.t))
    if transition is not None:
        timeline.transitions.append(Transition(transition.previous_stack, transition.stack, transition.t, None))
    return timeline
