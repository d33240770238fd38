"""`esb log plot` for an arm of any number of joints: one joint-position panel per joint, titled with the
names the JointState messages carry. Logs are scripted (tests/scripted_log.py)."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from scripted_log import Cycle, write_log

from esb_supervisor.cli import main
from esb_tools.logs.plot import (
    DPI,
    FIGURES,
    POSITIONS_FIGURE,
    _joint_positions,
    positions_figure_size,
    read_series,
)
from esb_tools.logs.read import LogFile

DT = 0.003  # [s]
UR5_JOINTS = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]


def write(path: Path, joints: list[str]) -> Path:
    """A velocity-mode run of 200 cycles, p1 then p2 < p1 with a transition, commanding every joint."""
    cycles = []
    for k in range(200):
        stack = "p1" if k < 100 else "p2 < p1"
        p = 1.0 if k < 100 else min((k - 100) / 40, 1.0)
        u = [0.1 * (j + 1) * math.sin(0.05 * k + j) for j in range(len(joints))]
        cycles.append(Cycle(k * DT, stack, u, "p1" if p < 1 else "", p, {"p1": -1 / (k + 1), "p2": -0.5}))
    write_log(path, cycles, robot="ur5", model="ur5", joints=joints)
    return path


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_six_joint_log_plots_every_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = write(tmp_path / "ur5.mcap", UR5_JOINTS)
    assert main(["log", "plot", str(log), "-o", str(tmp_path / "plots")]) == 0
    written = capsys.readouterr().out.splitlines()
    assert sorted(Path(p).name for p in written) == sorted(FIGURES)
    for name, (w_in, h_in) in FIGURES.items():
        if name == POSITIONS_FIGURE:
            w_in, h_in = positions_figure_size(6)  # three rows of two panels
        figure = tmp_path / "plots" / name
        assert png_size(figure) == (int(w_in * DPI), int(h_in * DPI)), name
        assert figure.stat().st_size > 10_000, name  # axes and lines, not an empty canvas
    assert positions_figure_size(6) == (10, 6.0) and positions_figure_size(7) == FIGURES[POSITIONS_FIGURE]


@pytest.mark.parametrize("joints", [UR5_JOINTS, [f"j{i}" for i in range(1, 10)]])
def test_one_position_panel_per_joint_titled_with_its_name(tmp_path: Path, joints: list[str]) -> None:
    with LogFile(write(tmp_path / "run.mcap", joints)) as log:
        series = read_series(log)
    assert series.joint_names == joints
    fig = plt.figure(figsize=positions_figure_size(len(joints)))
    try:
        _joint_positions(series, fig)
        panels = [ax for ax in fig.axes if ax.axison]
        assert [ax.get_title() for ax in panels] == joints
        assert len(fig.axes) == 2 * math.ceil(len(joints) / 2)  # an odd count leaves one panel hidden
        assert all(len(ax.get_lines()) == 1 for ax in panels)  # measured q (the script has no q_d)
        assert panels[-1].get_xlabel() == "time [s]"
    finally:
        plt.close(fig)
