"""esb_runtime.realtime: SCHED_FIFO for every thread of a process (threads started later inherit it), undone by
best_effort(); refused cleanly without the privilege; the shared --rt-priority flag rejects bad values."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import pytest

from esb_runtime import realtime

# Run in a child: the pytest process itself must not become SCHED_FIFO.
CHILD = """
import json, os, threading, time
from esb_runtime import realtime
before = threading.Thread(target=time.sleep, args=(2,)); before.start()
result = realtime.make_realtime(7)
after = threading.Thread(target=time.sleep, args=(0.5,)); after.start()
policies = {t: os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")}
prios = {t: os.sched_getparam(int(t)).sched_priority for t in policies}
realtime.best_effort()
reset = {t: os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")}
print(json.dumps(dict(priority=result.priority, threads=result.threads, problems=result.problems,
                      text=result.describe(), policies=policies, prios=prios, reset=reset)))
"""


def _root_or_cap() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except PermissionError:
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling API needed")
def test_every_thread_becomes_sched_fifo_and_best_effort_undoes_it():
    out = json.loads(
        subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, check=True, timeout=30).stdout
    )
    if not _root_or_cap():
        assert out["priority"] == 0 and "CAP_SYS_NICE" in out["problems"][0], out
        assert set(out["policies"].values()) == {os.SCHED_OTHER}
        return
    assert out["priority"] == 7 and out["threads"] >= 2, out
    assert len(out["policies"]) >= 3  # main, the thread from before, the one started after
    assert set(out["policies"].values()) == {os.SCHED_FIFO} and set(out["prios"].values()) == {7}
    assert set(out["reset"].values()) == {os.SCHED_OTHER}
    assert out["text"].startswith("SCHED_FIFO 7 on ")


def test_priority_zero_changes_nothing_and_out_of_range_is_refused():
    result = realtime.make_realtime(0)
    assert result.priority == 0 and result.describe() == "normal scheduling"
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    with pytest.raises(ValueError, match=r"1\.\.98"):
        realtime.make_realtime(99)


def test_the_flag_takes_its_default_and_rejects_bad_values(capsys):
    def parse(argv, default=0):
        parser = argparse.ArgumentParser(prog="svc")
        realtime.add_priority_flag(parser, default)
        return parser.parse_args(argv).rt_priority

    assert parse([]) == 0 and parse(["--rt-priority", "40"]) == 40
    assert parse([], 30) == 30 and parse(["--rt-priority", "0"], 30) == 0  # the system file's, under the flag
    for bad in (["--rt-priority", "120"], ["--rt-priority", "high"]):
        with pytest.raises(SystemExit):
            parse(bad)
        assert "--rt-priority" in capsys.readouterr().err
