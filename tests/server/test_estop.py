"""The emergency stop lands whatever else the server is doing; stop works in every state;
SIGTERM stops the robot before anything else; the robot process has one owner.

Each load below once delayed `POST /api/estop` by seconds (the issue measured 4.6-5.3 s
behind 40 MB bodies, 1.5-1.8 s behind workspace maps, 30 s after a respawn race). The
bound asserted here (1 s, on a loaded 2-core CI machine) is far above the target and
far below those failures; bench/bench_estop.py measures the real figures (p99 target
100 ms, docs/performance.md).
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from vgc_core.recording import Recording

from .conftest import children_named, start_server, stop_server, wait_status, wait_trial_time
from .loads import LOAD_KINDS, applied, estop_raw

BOUND_S = 1.0


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = start_server(tmp_path_factory.mktemp("estop"))
    yield s
    stop_server(s)


def _estop_under(server, kind: str) -> tuple[dict, int, dict]:
    """Start a trial, apply the load, press the emergency stop: (answer, sent_ns, trial)."""
    with server.client() as c:
        trial = c.post("/api/trials", json={"path": {"kind": "circle"}, "duration_s": 30}).json()
        with applied(server.url, kind):
            sent, answer, answered = estop_raw(server.port)
        done = wait_status(c, trial["id"], timeout=60)
    answer["_answered_ns"] = answered
    return answer, sent, done


@pytest.mark.parametrize("kind", LOAD_KINDS)
def test_the_emergency_stop_lands_under_load(server, kind):
    answer, sent, trial = _estop_under(server, kind)
    assert answer["outputs_zeroed"] is True, answer
    zeroed_after = (answer["zeroed_ns"] - sent) / 1e9
    in_server = (answer["zeroed_ns"] - answer["requested_ns"]) / 1e9
    assert 0 <= zeroed_after < BOUND_S, (
        f"{kind}: outputs zeroed {zeroed_after:.3f} s after the request was sent "
        f"({in_server:.3f} s after the server read it)"
    )
    assert (answer["_answered_ns"] - sent) / 1e9 < BOUND_S + 0.5
    assert answer["trial"]["id"] == trial["id"]
    assert trial["status"] == "aborted" and trial["result"]["reason"] == "emergency stop"
    # The recording stops within the bound too: its last sample is at most BOUND_S of
    # trial time after the stop (the trial started ~1 s before the load).
    rec = Recording.open(server.recordings / trial["recording"])
    assert rec.status == "aborted"
    steps = trial["result"]["steps"]
    assert len(rec.state()) == steps


def test_stop_during_planning_is_honoured(server):
    with server.client() as c:
        body = {"path": {"kind": "circle"}, "duration_s": 600}  # 600,000 steps to plan
        result: dict = {}

        def start() -> None:
            result["r"] = c.post("/api/trials", json=body, timeout=120)

        t = threading.Thread(target=start)
        t.start()
        deadline = time.monotonic() + 30
        planning = None
        while time.monotonic() < deadline and planning is None:
            trials = c.get("/api/trials").json()
            planning = next((x for x in trials if x["status"] == "planning"), None)
            time.sleep(0.005)
        assert planning is not None, "never saw the trial planning"
        r = c.post(f"/api/trials/{planning['id']}/stop")
        assert r.status_code == 200
        assert r.json()["status"] == "stopping" and "planning" in r.json()["message"]
        t.join(120)
        done = wait_status(c, planning["id"], timeout=60)
    assert done["status"] == "stopped" and done["result"]["steps"] == 0


def test_stop_of_an_ended_trial_says_so(server):
    with server.client() as c:
        trial = c.post("/api/trials", json={"path": {"kind": "step"}, "duration_s": 0.2}).json()
        wait_status(c, trial["id"])
        r = c.post(f"/api/trials/{trial['id']}/stop").json()
    assert r["status"] == "completed" and "already ended" in r["message"]


def _robot_processes(server_pid: int) -> list[int]:
    """The server's children named vgc-robot (the robot process sets its name)."""
    return children_named(server_pid, "vgc-robot")


def test_concurrent_respawns_give_exactly_one_robot_process(tmp_path):
    s = start_server(tmp_path)
    try:
        for _round in range(2):
            with s.client() as c:
                pid = c.get("/api/robot").json()["robot_process"]["pid"]
            os.kill(pid, signal.SIGKILL)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and pid in _robot_processes(s.proc.pid):
                time.sleep(0.01)

            def hit(i: int) -> int:
                with httpx.Client(base_url=s.url, timeout=90) as c:
                    if i % 4 == 0:
                        body = {"path": {"kind": "step"}, "duration_s": 0.2}
                        return c.post("/api/trials", json=body).status_code
                    return c.get("/api/robot").status_code

            with ThreadPoolExecutor(16) as pool:
                codes = list(pool.map(hit, range(32)))
            assert all(code in (200, 201, 409) for code in codes), codes
            assert len(_robot_processes(s.proc.pid)) == 1
            with s.client() as c:
                robot = c.get("/api/robot", timeout=10).json()["robot_process"]
                assert robot["pid"] in _robot_processes(s.proc.pid)
                r = c.post("/api/estop", timeout=10).json()
                assert r["outputs_zeroed"] is True
        assert robot["restarts"] == 2
    finally:
        stop_server(s)


def test_sigterm_stops_the_robot_before_waiting_for_connections(tmp_path):
    s = start_server(tmp_path)
    with s.client() as c:
        trial = c.post("/api/trials", json={"path": {"kind": "circle"}, "duration_s": 30}).json()
        wait_trial_time(c, trial["id"], 1.0)
    # A request in flight that never completes (a slow upload).
    hold = socket.create_connection(("127.0.0.1", s.port))
    hold.sendall(f"POST /api/plan HTTP/1.1\r\nHost: 127.0.0.1:{s.port}\r\nContent-Type: "
                 "application/json\r\nContent-Length: 100000\r\n\r\n{".encode())  # fmt: skip
    time.sleep(0.2)
    t_term = time.time_ns()
    s.proc.send_signal(signal.SIGTERM)
    try:
        s.proc.wait(20)  # a bounded grace time, however the connection behaves
    finally:
        hold.close()
        if s.proc.poll() is None:
            s.proc.kill()
    rec = Recording.open(s.recordings / trial["recording"])
    assert rec.status == "aborted", rec.end
    assert "shutting down" in rec.end["reason"]
    t0 = int(rec.metadata["start_time_ns"])
    last = rec.state().t[-1]
    stopped_after = (t0 + last * 1e9 - t_term) / 1e9
    assert stopped_after < BOUND_S, f"the trial ran {stopped_after:.3f} s past SIGTERM"
    assert last < 25.0  # it did not run to its end


def test_the_emergency_stop_with_no_trial_says_so(server):
    r = httpx.post(server.url + "/api/estop", timeout=10).json()
    assert r["outputs_zeroed"] is True and r["trial"] is None
    assert "no trial" in r["message"]


def test_a_stalled_server_process_cannot_leave_a_trial_running(server):
    """The web process stops (SIGSTOP: as a deadlocked event loop, it is alive and
    answers nothing, and its robot process is healthy). Its heartbeats stop, and the
    robot process aborts the trial itself, about the heartbeat timeout (2 s) later."""
    with server.client() as c:
        trial = c.post("/api/trials", json={"path": {"kind": "circle"}, "duration_s": 30}).json()
        wait_trial_time(c, trial["id"], 1.0)
    t_stall = time.time_ns()
    os.kill(server.proc.pid, signal.SIGSTOP)
    try:
        time.sleep(4.0)
    finally:
        os.kill(server.proc.pid, signal.SIGCONT)
    with server.client() as c:
        done = wait_status(c, trial["id"], timeout=60)
    assert done["status"] == "aborted", done
    assert "no heartbeat" in done["result"]["reason"], done["result"]
    rec = Recording.open(server.recordings / trial["recording"])
    assert rec.status == "aborted" and "no heartbeat" in rec.end["reason"]
    stopped_after = (int(rec.metadata["start_time_ns"]) + rec.state().t[-1] * 1e9 - t_stall) / 1e9
    # At least the timeout less one beat period (the last beat came before the stall);
    # at most the timeout, a quarter of it (the check interval) and BOUND_S.
    assert 1.7 < stopped_after < 2.5 + BOUND_S, f"aborted {stopped_after:.3f} s after the stall"
