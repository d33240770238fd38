"""`esb log plot` on a torque-mode log: a figure of each joint's torque against its bounds ±u_max, for any
number of joints; velocity-mode logs do not get it. Logs are scripted (tests/scripted_log.py)."""

from __future__ import annotations

import math
import struct
import subprocess
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scripted_log import Cycle, write_log

from esb_runtime.modes import Mode
from esb_tools.logs.plot import DPI, FIGURES, TORQUE_FIGURE, _joint_torques, read_series, torque_figure_size
from esb_tools.logs.read import LogFile

DT = 0.003  # [s]


def torque(k: int, j: int) -> float:
    """tau_j [Nm] of cycle k: a different sine per joint."""
    return (j + 1) * math.sin(0.05 * k + j)


def limit(j: int) -> float:
    """u_max of joint j [Nm]."""
    return 2.0 * (j + 1)


def write(path: Path, n_joints: int, mode: Mode) -> Path:
    cycles = []
    for k in range(300):
        stack = "p1" if k < 150 else "p2 < p1"
        p = 1.0 if k < 150 else min((k - 150) / 50, 1.0)
        tau = [torque(k, j) for j in range(n_joints)]
        cycles.append(
            Cycle(
                k * DT,
                stack,
                tau,
                "p1" if p < 1 else "",
                p,
                {"p1": -1 / (k + 1), "p2": -2 / (k + 1)},
                {"joint_limits": 0.5},
                mode,
                tau if mode is Mode.TORQUE else (),
                [limit(j) for j in range(n_joints)] if mode is Mode.TORQUE else (),
            )
        )
    write_log(path, cycles)
    return path


def esb(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "esb_supervisor", *args], capture_output=True, text=True, timeout=120)


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_torque_log_gets_the_torque_figure(tmp_path: Path) -> None:
    log = write(tmp_path / "torque.mcap", 3, Mode.TORQUE)
    result = esb("log", "plot", str(log), "-o", str(tmp_path / "plots"))
    assert result.returncode == 0, result.stderr
    figure = tmp_path / "plots" / TORQUE_FIGURE
    assert str(figure) in result.stdout.splitlines()
    w_in, h_in = torque_figure_size(3)
    assert png_size(figure) == (int(w_in * DPI), int(h_in * DPI))
    assert figure.stat().st_size > 20_000  # axes, lines and labels, not an empty canvas
    for name in FIGURES:  # the velocity-mode figures are still drawn
        assert (tmp_path / "plots" / name).exists()


def test_velocity_log_gets_no_torque_figure(tmp_path: Path) -> None:
    log = write(tmp_path / "velocity.mcap", 7, Mode.VELOCITY)
    result = esb("log", "plot", str(log), "-o", str(tmp_path / "plots"))
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == sorted(FIGURES)


@pytest.mark.parametrize("n_joints", [1, 6, 9])
def test_torque_panels_draw_each_joint_against_its_bounds(tmp_path: Path, n_joints: int) -> None:
    with LogFile(write(tmp_path / "torque.mcap", n_joints, Mode.TORQUE)) as log:
        series = read_series(log)
    fig = plt.figure(figsize=torque_figure_size(n_joints))
    try:
        _joint_torques(series, fig)
        panels = [ax for ax in fig.axes if ax.axison]
        assert len(panels) == n_joints and len(fig.axes) == 2 * math.ceil(n_joints / 2)
        k = np.arange(300)
        for j, ax in enumerate(panels):
            tau, upper, lower = ax.get_lines()
            np.testing.assert_allclose(tau.get_xdata(), k * DT)
            np.testing.assert_allclose(tau.get_ydata(), [torque(i, j) for i in k])
            np.testing.assert_allclose(upper.get_ydata(), limit(j))
            np.testing.assert_allclose(lower.get_ydata(), -limit(j))
            assert upper.get_linestyle() == lower.get_linestyle() == "--"
            assert ax.get_title() == f"joint_{j + 1}"  # the name in the JointState messages
    finally:
        plt.close(fig)
