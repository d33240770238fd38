"""The newest simulation snapshot in shared memory: one writer that never waits, one reader (a seqlock).

Layout (float64 slots of a multiprocessing RawArray, so it passes to a spawned process and needs no
name or resource tracker): [version, state seq, sim stamp, qpos..., obstacle rows...] (esb_robots.obstacle_geoms:
SLOTS rows of ROW floats, zero for none). The writer makes the version
odd, writes, makes it even; the reader retries while it is odd or changed during its copy. version/2
is the number of snapshots written, so a reader also sees how many it missed. This relies on stores
becoming visible in program order (x86-64); numpy copies are plain loads and stores.
"""

from __future__ import annotations

from multiprocessing.context import BaseContext

import numpy as np

from esb_robots import obstacle_geoms
from esb_simulator.physics import Snapshot

_HEADER = 3  # version, seq, stamp
_OBSTACLES = obstacle_geoms.SLOTS * obstacle_geoms.ROW  # floats of the obstacle rows, after qpos


class SnapshotBuffer:
    def __init__(self, ctx: BaseContext, nq: int) -> None:
        self.shared = ctx.RawArray("d", _HEADER + nq + _OBSTACLES)  # zero-filled: version 0, nothing written yet
        self._slots = np.frombuffer(self.shared, dtype=np.float64)

    @classmethod
    def attach(cls, shared) -> SnapshotBuffer:
        """The same buffer in the process it was passed to."""
        buffer = cls.__new__(cls)
        buffer.shared = shared
        buffer._slots = np.frombuffer(shared, dtype=np.float64)
        return buffer

    def write(self, snapshot: Snapshot) -> None:
        slots = self._slots
        version = slots[0]
        slots[0] = version + 1
        slots[1] = snapshot.seq  # exact: a float64 holds integers up to 2**53
        slots[2] = snapshot.stamp
        slots[_HEADER:-_OBSTACLES] = snapshot.qpos
        slots[-_OBSTACLES:] = 0.0 if snapshot.obstacles is None else snapshot.obstacles.ravel()
        slots[0] = version + 2

    def read(self, attempts: int = 100) -> tuple[int, Snapshot] | None:
        """(snapshots written so far, the newest one); None before the first one, or while a write
        stays in progress (a writer killed mid-write must not hang the reader)."""
        slots = self._slots
        for _ in range(attempts):
            before = slots[0]
            if before % 2:
                continue
            copy = slots.copy()
            if slots[0] == before:
                count = int(before) // 2
                if not count:
                    return None
                rows = copy[-_OBSTACLES:].reshape(obstacle_geoms.SLOTS, obstacle_geoms.ROW)
                return count, Snapshot(int(copy[1]), float(copy[2]), copy[_HEADER:-_OBSTACLES], rows)
        return None
