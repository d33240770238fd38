"""Hosts as network namespaces (esb_supervisor.hosts) under `esb up`, as root: three hosts, two robots; the left
robot's controller on another host than its simulator. That host's link down: the left robot holds (its
simulator's watchdog), the right robot, wholly on one host, runs on; the link up: the left robot resumes by
itself. Real time, without cameras."""

from __future__ import annotations

import os
import time

import pytest
from fleet_support import Up, link, robot_holds, three_hosts_system
from supervisor_support import free_port

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root"),
]


def test_a_partition_holds_only_the_robot_across_it_and_it_resumes(tmp_path):
    system = tmp_path / "hosts.yaml"
    system.write_text(three_hosts_system(free_port()))
    up = Up("-f", str(system), "--no-camera", "--until", "14", "--log", str(tmp_path / "run.mcap"), cwd=tmp_path)
    try:
        brain = up.wait_for(r"host brain: network namespace (\S+), address \S+, link (\S+)", 30)
        up.wait_for(r"right: alive: controller, recorder, simulator", 180)
        time.sleep(3.0)
        down = link(brain.group(1), brain.group(2), up=False)
        time.sleep(1.5)
        back = link(brain.group(1), brain.group(2), up=True)
        assert up.wait(240) == 0, up.text[-4000:]
    finally:
        up.stop()
    assert "not alive" not in up.text and "restarting" not in up.text, up.text[-3000:]
    left, right = robot_holds(tmp_path / "run.left.mcap"), robot_holds(tmp_path / "run.right.mcap")
    # The holds over the partition (one may have begun just before it: a late cycle's, on this loaded machine).
    during = [(start, d) for start, d in left.holds if start <= back and (d is None or start + d * 1e9 >= down)]
    assert during, (down, back, left.holds)  # the left robot held while its controller was cut off
    longest = max((d for _, d in during), key=lambda d: float("inf") if d is None else d)
    assert longest is not None  # that hold ended before the run did: it resumed by itself
    assert longest >= 0.5 * (back - down) / 1e9, during  # a hold for the partition, not a late cycle's
    # The right robot ran on: on a loaded machine it has its short holds of late cycles (bench/fleet.py counts
    # them; 0.33 s the longest seen with other work running), none for the partition's length.
    limit = 0.5 * (back - down) / 1e9
    assert all(d is not None and d < limit for s, d in right.holds if down - 1e9 <= s <= back + 5e9), right.holds
    assert right.states > 0 and left.states > 0
