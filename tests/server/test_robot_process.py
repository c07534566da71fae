"""The robot process: the loop runs outside the web process, and neither side's death
loses a recording or leaves the robot driven."""

from __future__ import annotations

import os
import pickle
import signal
import time

import pytest

from server.errors import RobotProcessDied
from vgc_core import InvalidParameter, UnreachablePath
from vgc_core.errors import RecordingWriteError
from vgc_core.recording import Recording

from .conftest import (
    children_named,
    settle,
    start_server,
    stop_server,
    wait_status,
    wait_trial_time,
)


@pytest.fixture
def server(module_server):
    """One server for the module's tests that kill or terminate only the robot process
    (it respawns); each leaves the server idle."""
    yield module_server
    settle(module_server)


@pytest.fixture
def own_server(tmp_path):
    """A server of its own, for the test that kills the server itself."""
    s = start_server(tmp_path)
    yield s
    stop_server(s)


def _wait_gone(pid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize(
    "err",
    [
        InvalidParameter("radius_m", 5.0, "a radius from 1 mm to 0.3 m"),
        UnreachablePath(3, 0.003, (0.05, 0.0, 1.5), "the point is out of reach"),
        RecordingWriteError("disk full"),
        RobotProcessDied("the robot process exited (exit code -9)"),
    ],
)
def test_errors_cross_the_process_boundary_intact(err):
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err) and str(back) == str(err)
    assert back.__dict__ == err.__dict__


def test_the_loop_runs_in_its_own_process_with_a_priority(server):
    with server.client() as c:
        robot = c.get("/api/robot").json()
    proc = robot["robot_process"]
    assert proc["pid"] not in (None, server.proc.pid, os.getpid())
    os.kill(proc["pid"], 0)  # alive
    assert proc["priority"] in ("SCHED_FIFO 10", "nice -10", "normal")
    if os.geteuid() == 0:  # root may ask for real-time scheduling, and gets it
        assert proc["priority"] == "SCHED_FIFO 10"
    assert proc["viewer_blocks_dropped"] == 0
    # The web process runs above ordinary work too (its event loop carries the e-stop),
    # below the loop; its worker pool below ordinary work, whatever the web process has.
    with server.client() as c:
        web = c.get("/api/health").json()["web_priority"]
    assert web == ("nice -5" if os.geteuid() == 0 else "normal")
    assert os.getpriority(os.PRIO_PROCESS, server.proc.pid) == (-5 if os.geteuid() == 0 else 0)


def test_a_crashed_robot_process_aborts_the_trial_keeps_the_file_and_restarts(server):
    with server.client() as c:
        before = c.get("/api/robot").json()["robot_process"]
        first = before["pid"]
        trial = c.post("/api/trials", json={"path": {"kind": "circle"}, "duration_s": 20}).json()
        wait_trial_time(c, trial["id"], 1.0)
        os.kill(first, signal.SIGKILL)
        done = wait_status(c, trial["id"], timeout=30)
        assert done["status"] == "aborted"
        assert "robot process exited" in done["result"]["reason"]
        assert "-9" in done["result"]["reason"]
        # The next trial starts a new robot process and runs to its end.
        again = c.post("/api/trials", json={"path": {"kind": "step"}, "duration_s": 0.5}).json()
        assert wait_status(c, again["id"])["status"] == "completed"
        robot = c.get("/api/robot").json()["robot_process"]
        assert robot["pid"] != first and robot["restarts"] == before["restarts"] + 1
    # Killed mid-write, the recording still opens, says it was cut short, and keeps
    # the samples written before the crash (about a second of them).
    rec = Recording.open(server.recordings / trial["recording"])
    assert rec.status == "incomplete" and len(rec.state()) > 300


def test_a_terminated_robot_process_finishes_the_recording(server):
    with server.client() as c:
        pid = c.get("/api/robot").json()["robot_process"]["pid"]
        trial = c.post("/api/trials", json={"path": {"kind": "line"}, "duration_s": 20}).json()
        wait_trial_time(c, trial["id"], 0.8)
        os.kill(pid, signal.SIGTERM)
        done = wait_status(c, trial["id"], timeout=30)
    assert done["status"] == "aborted"
    assert done["result"]["reason"] == "the robot process was terminated"
    rec = Recording.open(server.recordings / trial["recording"])
    assert rec.status == "aborted" and len(rec.state()) == done["result"]["steps"] > 300


def test_when_the_server_dies_the_robot_process_stops_and_closes_the_recording(own_server):
    server = own_server
    with server.client() as c:
        pid = c.get("/api/robot").json()["robot_process"]["pid"]
        trial = c.post("/api/trials", json={"path": {"kind": "spiral"}, "duration_s": 30}).json()
        wait_trial_time(c, trial["id"], 0.8)
    server.proc.kill()  # SIGKILL: no shutdown of any kind in the web process
    server.proc.wait(10)
    assert _wait_gone(pid, 15), "the robot process outlived the server"
    rec = Recording.open(server.recordings / trial["recording"])
    assert rec.status == "aborted" and rec.end["reason"] == "the server process ended"
    assert len(rec.state()) > 300


def test_planning_errors_come_back_as_4xx_from_the_robot_process(server):
    with server.client() as c:
        r = c.post("/api/trials", json={"path": {"kind": "circle", "radius_m": 0.29}})
        assert r.status_code == 422 and "path refused" in r.json()["message"]
        ok = c.post("/api/trials", json={"path": {"kind": "step"}, "duration_s": 0.3}).json()
        assert wait_status(c, ok["id"])["status"] == "completed"


def test_many_readers_of_the_robot_state_share_one_request(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    from server.robot import RobotProcess
    from server.settings import Settings

    robot = RobotProcess(Settings(recordings=tmp_path), lambda *a: None, lambda *a: None)
    try:
        robot.ensure_ready()
        first = robot.describe(max_age_s=0)
        ids = robot._child._ids
        before = next(ids)
        with ThreadPoolExecutor(50) as pool:
            answers = list(pool.map(lambda _: robot.describe(max_age_s=10), range(200)))
        asked = next(ids) - before - 1
        assert asked == 0 and all(a == first for a in answers)  # the cached answer
        robot.describe(max_age_s=0)
        assert next(ids) - before - 2 == 1  # a stale cache asks the child again
        assert first["process"]["pid"] == robot.pid and first["config"] == [0.0] * 4
    finally:
        robot.close()
    assert not robot._child.process.is_alive()


def test_serve_runs_a_chosen_simulated_plant(tmp_path):
    s = start_server(tmp_path, "--plant", "two_mass", "--plant-option", "friction_n=2",
                     "--arm-damping-scale", "0.5")  # fmt: skip
    try:
        with s.client() as c:
            plant = c.get("/api/robot").json()["description"]["plant"]
            assert plant["kind"] == "two_mass" and plant["friction_n"] == 2.0
            body = {"path": {"kind": "step"}, "duration_s": 0.5, "controller": "pid",
                    "gains": {"kp": 20, "ki": 2, "kd": 0.2}}  # fmt: skip
            trial = c.post("/api/trials", json=body).json()
            done = wait_status(c, trial["id"])
            assert done["status"] == "completed", done["result"]["reason"]
    finally:
        stop_server(s)
    with Recording.open(s.recordings / trial["recording"]) as rec:
        text = str(rec.metadata)
    assert "two_mass" in text and "damping_scale" in text


def test_serve_refuses_a_bad_plant_option_with_a_sentence(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "vgc_cli", "serve", "--plant-option", "banana=1"],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode != 0 and "banana" in r.stderr and "friction" not in r.stdout


def test_an_answer_that_arrives_before_its_callback_does_not_deadlock_the_server(tmp_path):
    """The cause of issue 12's lost emergency stops, caught with py-spy: when the robot
    process answered a Describe before ``describe_future`` had added its done-callback,
    the callback ran at once in the event loop's thread and took ``_describe_lock``,
    which that thread already held: the event loop stopped for good (every request,
    the emergency stop included, accepted by the kernel and never answered). Here the
    answer is always already there when the callback is added."""
    import threading
    from concurrent.futures import Future

    from server.robot import RobotProcess
    from server.settings import Settings

    class AnswersAtOnce:
        alive = True

        def request(self, _make, **_kw) -> Future:
            done: Future = Future()
            done.set_result({"config": [0.0] * 4})
            return done

    robot = RobotProcess(Settings(recordings=tmp_path), lambda *a: None, lambda *a: None)
    robot._child = AnswersAtOnce()
    got: list = []
    worker = threading.Thread(target=lambda: got.append(robot.describe_future(0).result(1)),
                              daemon=True)  # fmt: skip
    worker.start()
    worker.join(5)
    assert not worker.is_alive(), "describe_future deadlocked on its own lock"
    assert got == [{"config": [0.0] * 4}]
    assert robot.describe_future(10).result(1) == got[0]  # and the answer was cached


def test_heavy_requests_run_in_workers_below_ordinary_work(server):
    """Workspace maps, plans, comparisons run in worker processes at nice 10: an absolute
    value, not relative to the web process (which may run at nice -5)."""
    with server.client() as c:
        assert c.get("/api/workspace?points=5&plane=xz", timeout=120).status_code == 200
    workers = children_named(server.proc.pid, "vgc-work")
    assert workers, "no worker process"
    assert {os.getpriority(os.PRIO_PROCESS, pid) for pid in workers} == {10}
