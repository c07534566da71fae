"""Thread scheduling of the robot process: the loop preempts everything, its helpers
sit between it and the rest of the machine, and nothing else is raised."""

from __future__ import annotations

import os
import threading
import time

import pytest

from server.realtime import BACKGROUND_FIFO_PRIORITY, FIFO_PRIORITY, Scheduling

from .conftest import wait_status

ROOT = os.geteuid() == 0


def _policy(tid: int = 0) -> tuple[int, int]:
    return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority


def _in_thread(fn):
    out: list = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join()
    return out[0]


def test_off_changes_nothing():
    def run():
        s = Scheduling("off")
        s.raised()
        return s.description, _policy()

    assert _in_thread(run) == ("normal", (os.SCHED_OTHER, 0))


@pytest.mark.skipif(not ROOT, reason="real-time scheduling needs root or CAP_SYS_NICE")
def test_fifo_is_per_thread_and_inherited_until_lowered():
    def run():
        s = Scheduling("auto")
        assert s.description == f"SCHED_FIFO {FIFO_PRIORITY}"
        assert _policy() == (os.SCHED_OTHER, 0)  # probing leaves the thread ordinary
        s.raised()
        raised = _policy()
        child = _in_thread(_policy)  # a thread started by a raised one inherits
        lowered = _in_thread(lambda: (Scheduling.normal_thread(), _policy())[1])
        s.background()
        background = _policy()
        s.normal()
        return raised, child, lowered, background, _policy()

    raised, child, lowered, background, normal = _in_thread(run)
    assert raised == child == (os.SCHED_FIFO, FIFO_PRIORITY)
    assert lowered == normal == (os.SCHED_OTHER, 0)
    assert background == (os.SCHED_FIFO, BACKGROUND_FIFO_PRIORITY)
    assert _policy() == (os.SCHED_OTHER, 0)  # the test's own thread never changed


@pytest.mark.skipif(not ROOT, reason="real-time scheduling needs root or CAP_SYS_NICE")
def test_during_a_trial_only_the_loop_and_commands_run_first(server):
    with server.client() as c:
        pid = c.get("/api/robot").json()["robot_process"]["pid"]
        trial = c.post("/api/trials", json={"path": {"kind": "circle"}, "duration_s": 3}).json()
        time.sleep(1.0)
        policies = {}
        for tid in os.listdir(f"/proc/{pid}/task"):
            try:
                policies[int(tid)] = _policy(int(tid))
            except ProcessLookupError:
                continue
        assert wait_status(c, trial["id"])["status"] == "completed"
    top = [p for p in policies.values() if p == (os.SCHED_FIFO, FIFO_PRIORITY)]
    mid = [p for p in policies.values() if p == (os.SCHED_FIFO, BACKGROUND_FIFO_PRIORITY)]
    assert len(top) == 3, policies  # the command and emergency-stop threads, the loop
    assert len(mid) == 2, policies  # the recorder's writer and the sender of blocks
    others = set(policies.values()) - {(os.SCHED_FIFO, FIFO_PRIORITY),
                                       (os.SCHED_FIFO, BACKGROUND_FIFO_PRIORITY)}  # fmt: skip
    assert others <= {(os.SCHED_OTHER, 0)}, policies
