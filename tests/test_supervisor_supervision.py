"""`esb up`'s restart rules (esb_supervisor.supervision) on a fake clock: backoff, reset, giving up, log files."""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass

import pytest
from supervisor_support import up_options

from esb_robots.scenario import StackChange
from esb_runtime.backoff import BackoffPolicy
from esb_supervisor import launcher, supervision

POLICY = BackoffPolicy(initial_delay_s=0.5, max_delay_s=10.0, stable_after_s=30.0, max_restarts=5, window_s=120.0)


def test_exit_descriptions():
    assert supervision.describe_exit(3) == "exited with code 3"
    assert supervision.describe_exit(0) == "exited with code 0"
    assert supervision.describe_exit(-9) == "exited (signal 9, SIGKILL)"
    assert supervision.describe_exit(-200) == "exited (signal 200)"


def test_a_restarted_recorder_gets_the_next_free_file(tmp_path):
    first = tmp_path / "run-1.mcap"
    first.touch()
    assert supervision.next_log_path(first) == tmp_path / "run-1.1.mcap"
    (tmp_path / "run-1.1.mcap").touch()
    assert supervision.next_log_path(first) == tmp_path / "run-1.2.mcap"
    command = ["python", "-m", "esb_recorder", "--log", str(first), "--foxglove"]
    assert supervision.with_log(command, tmp_path / "x.mcap") == [*command[:4], str(tmp_path / "x.mcap"), "--foxglove"]


def test_current_stack_is_the_last_applied_change():
    timeline = (StackChange(0, "empty"), StackChange(1, "p1 < v"), StackChange(9, "p1 < z3 < v"))
    assert supervision.current_stack(timeline, None, []) is None
    assert supervision.current_stack(timeline, 0.5, []) == "empty"
    assert supervision.current_stack(timeline, 9.0, []) == "p1 < z3 < v"
    assert supervision.current_stack(timeline, 12.0, [timeline[2]]) == "p1 < v"  # rejected: the previous holds


@dataclass
class FakeService:
    name: str
    code: int | None = None  # None: running
    started_at: float = 0.0

    def died(self) -> bool:
        return self.code is not None

    def returncode(self) -> int | None:
        return self.code


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _supervisor(services, clock, startup_s=1.0, comes_back=lambda s: True):
    """A supervisor whose restarted services are alive `startup_s` after their start (or die then)."""
    lines, events, backs, started = [], [], [], {}

    def restart(service):
        service.code, service.started_at = None, clock()
        started[service.name] = clock()

    def alive(service):
        if clock() - started[service.name] < startup_s:
            return False
        if not comes_back(service):
            service.code = 1
            return False
        return True

    sup = supervision.Supervisor(
        services,
        restart,
        alive,
        lambda s: backs.append(s.name),
        lines.append,
        lambda state, message, counters: events.append((state, message, counters)),
        POLICY,
        clock,
        startup_timeout_s=10.0,
    )
    return sup, lines, events, backs


def _run(sup, clock, seconds, step=0.1):
    for _ in range(round(seconds / step)):
        sup.check()
        clock.now += step


def test_supervisor_restarts_a_dead_service_without_blocking_and_says_so():
    clock = Clock()
    vision, controller = FakeService("vision", -9), FakeService("controller")
    sup, lines, events, backs = _supervisor([vision, controller], clock)
    sup.check()
    assert sup.away("vision") and not sup.away("controller") and vision.died()  # not yet: 0.5 s to wait
    assert lines == [
        "vision exited (signal 9, SIGKILL); restarting in 0.5 s (restart 1); "
        "the controller suspends the vision task meanwhile"
    ]
    _run(sup, clock, 3.0)
    assert not vision.died() and not sup.away("vision") and backs == ["vision"]
    assert re.fullmatch(r"vision is back, 1\.[5-7] s after it died \(restart 1\)", lines[1]), lines[1]
    assert [e[0] for e in events] == ["restarting", "running"]
    assert events[0][1] == "vision exited (signal 9, SIGKILL); restarting in 0.5 s (restart 1)"
    assert events[1][2] == {"restarts_vision": 1.0, "restarts": 1.0}


def test_supervisor_gives_up_on_a_service_that_keeps_dying_at_start():
    clock = Clock()
    simulator = FakeService("simulator", 1)
    sup, lines, events, backs = _supervisor([simulator], clock, comes_back=lambda s: False)
    with pytest.raises(supervision.GaveUpError) as raised:
        _run(sup, clock, 60.0)
    assert "restarted 5 times within 120 s: giving up" in raised.value.reason
    delays = [line.split("restarting in ")[1].split(" s")[0] for line in lines if "restarting in" in line]
    assert delays == ["0.5", "1", "2", "4", "8"]
    assert events[-1][0] == "stopping" and backs == []
    assert "the simulated robot starts over" in lines[0]


def test_supervisor_gives_up_on_a_service_that_never_comes_alive():
    clock = Clock()
    recorder = FakeService("recorder", 2)
    sup, *_ = _supervisor([recorder], clock, startup_s=1000.0)
    with pytest.raises(supervision.GaveUpError) as raised:
        _run(sup, clock, 30.0)
    assert raised.value.reason.startswith("recorder not alive 10 s after its restart")


def test_up_options_default_to_restart_and_the_flag_parses():
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", action="append")
    parser.add_argument("--robot", default="iiwa")
    launcher.register(parser)
    assert parser.parse_args([]).on_failure is None  # not given: the system file's run.on_failure
    assert parser.parse_args(["--on-failure", "stop"]).on_failure == "stop"
    with pytest.raises(SystemExit):
        parser.parse_args(["--on-failure", "ignore"])
    assert up_options().on_failure == "restart"


def test_a_restarted_service_process_starts_a_new_process(tmp_path):
    service = launcher.ServiceProcess("once", [sys.executable, "-c", "raise SystemExit(4)"])
    env = launcher.service_env()
    service.start(env)
    first = service.popen
    first.wait(10)
    assert service.died() and service.returncode() == 4
    service.start(env)
    assert service.popen is not first
    service.popen.wait(10)
    assert service.returncode() == 4
