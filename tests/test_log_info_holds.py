"""`esb log info` tells the holds during the run from the hold at stop.

`esb up` stops the controller first, so a recording ends in the simulator's hold: that one is the stop's
(cycles.stop_hold), not one of the run's (cycles.holds).
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from e2e_system import free_port, log_info_json, play, up_env

from esb_tools.logs.cycles import StateSample, cycle_stats

REASON = "no fresh command for 5 cycles"


def _states(holding: set[int], n: int = 100) -> list[StateSample]:
    return [
        StateSample(k * 0.003, k, k * 0.003, k * 3_000_000, k in holding, REASON if k in holding else "")
        for k in range(1, n + 1)
    ]


def _answers(seqs) -> dict[int, int]:
    return {k: k * 3_000_000 + 500_000 for k in seqs}


def test_the_hold_after_the_last_command_is_the_stops_and_an_earlier_one_the_runs():
    holding = set(range(40, 50)) | set(range(91, 101))  # a controller restart, then the stop
    stats = cycle_stats(_states(holding), _answers([*range(1, 35), *range(50, 86)]))
    assert stats is not None
    assert [(round(h.t, 3), round(h.duration_s or 0, 3)) for h in stats.holds] == [(0.12, 0.03)]
    assert stats.stop_hold is not None and stats.stop_hold.duration_s is None
    assert stats.stop_hold.t == pytest.approx(91 * 0.003)


def test_a_hold_carries_the_simulation_time_of_its_first_state():
    # the scenario's end is on the simulation clock: bench/compose_loop.py counts the holds before it
    states = [
        StateSample(1.0 + k * 0.003, k, 5.0 + k * 0.003, k * 3_000_000, 40 <= k < 50, REASON if 40 <= k < 50 else "")
        for k in range(1, 101)
    ]
    stats = cycle_stats(states, _answers(range(1, 101)))
    assert stats is not None and len(stats.holds) == 1
    assert stats.holds[0].sim_t == pytest.approx(5.0 + 40 * 0.003)
    assert stats.holds[0].t == pytest.approx(1.0 + 40 * 0.003)


def test_a_hold_to_the_end_while_commands_still_come_is_the_runs():
    # the controller itself asks to hold (non-finite input) to the end of the log, answering every state
    stats = cycle_stats(_states(set(range(91, 101))), _answers(range(1, 101)))
    assert stats is not None and stats.stop_hold is None
    assert len(stats.holds) == 1 and stats.holds[0].duration_s is None


@pytest.mark.integration
@pytest.mark.slow
def test_a_recorded_run_reports_its_stop_hold_apart(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = tmp_path / "run.mcap"
    command = [sys.executable, "-m", "esb_supervisor", "up", "--no-camera", "--until", "3", "--log", str(log)]
    play([*command, "--on-failure", "stop", "--connect", endpoint], up_env(), tmp_path / "up.txt")
    cycles = log_info_json(log)["cycles"]
    stop = cycles["stop_hold"]
    assert stop is not None and stop["duration_s"] is None and "no fresh command" in stop["reason"]
    assert all(h["duration_s"] is not None for h in cycles["holds"])  # the run's: each one ended
    text = subprocess.run(
        [sys.executable, "-m", "esb_supervisor", "log", "info", str(log)], capture_output=True, text=True, check=True
    ).stdout
    assert f"watchdog holds  {len(cycles['holds'])} during the run" in text
    assert "hold at stop" in text and "until the end" in text.split("hold at stop")[1].splitlines()[0]


def test_the_states_after_the_last_answer_are_the_stops_not_missed_deadlines():
    # answered to state 80, then the controller stopped: 20 states unanswered, and one late answer in the run
    answers = _answers(range(1, 81))
    answers[30] += 3_000_000
    stats = cycle_stats(_states(set(range(86, 101))), answers)
    assert stats is not None
    assert stats.missed_deadlines == 1 and stats.missed_at_stop == 20
    assert stats.missed_deadlines_percent == pytest.approx(100 / 80)


def test_a_log_the_controller_never_answered_misses_every_deadline():
    stats = cycle_stats(_states(set()), {})
    assert stats is not None and stats.missed_deadlines == 100 and stats.missed_at_stop == 0
