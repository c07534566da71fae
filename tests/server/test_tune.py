"""Tuning from the browser on a real `vgc serve`: a job reports progress (polled and as
Server-Sent Events) and returns gains a trial can use; it is refused while a trial runs,
and a trial started while it runs cancels it (never two loads on the cores)."""

from __future__ import annotations

import json

import pytest

from tests.waiting import wait_until

from .conftest import settle, wait_status

SMALL = {"path": "step", "controller": "vg", "budget": 192, "duration_s": 1.5}


@pytest.fixture
def server(module_server):
    yield module_server
    with module_server.client() as c:
        for job in c.get("/api/tune").json():
            if job["status"] == "running":
                c.post(f"/api/tune/{job['id']}/cancel")
    settle(module_server)


def test_a_tune_job_streams_progress_and_returns_gains_a_trial_can_use(server):
    with server.client() as c:
        r = c.post("/api/tune", json=SMALL)
        assert r.status_code == 202, r.text
        job = r.json()
        events = []
        with c.stream("GET", f"/api/tune/{job['id']}/events", timeout=300) as stream:
            assert stream.headers["content-type"].startswith("text/event-stream")
            for line in stream.iter_lines():
                if line.startswith("data: "):
                    events.append(json.loads(line[6:]))
        assert events[-1]["status"] == "completed", events[-1]
        used = [e["progress"].get("vg", {}).get("used", 0) for e in events]
        assert used == sorted(used) and used[-1] == 192  # progress only goes forward
        assert any(0 < e["fraction"] < 1 for e in events)
        result = c.get(f"/api/tune/{job['id']}").json()["results"]["vg"]
        assert set(result["gains"]) == {"k1", "ki", "k2"} and result["mean_S"] > 0
        assert result["evaluations"] == 192
        # The gains go straight into a trial.
        trial = c.post("/api/trials", json={"path": {"kind": "step"}, "controller": "vg",
                                           "gains": result["gains"], "duration_s": 0.5,
                                           "record": False}).json()  # fmt: skip
        done = wait_status(c, trial["id"])
        assert done["status"] == "completed"
        assert done["result"]["controller"]["gains"]["k1"] == pytest.approx(result["gains"]["k1"])


def test_tuning_never_shares_the_robot_with_a_trial(server):
    with server.client() as c:
        trial = c.post("/api/trials", json={"duration_s": 5, "record": False}).json()
        refused = c.post("/api/tune", json=SMALL)
        assert refused.status_code == 409 and refused.json()["error"] == "trial_running"
        c.post(f"/api/trials/{trial['id']}/stop")
        wait_status(c, trial["id"])
        job = c.post("/api/tune", json={**SMALL, "budget": 2000}).json()
        assert c.post("/api/tune", json=SMALL).json()["error"] == "tune_conflict"
        trial = c.post("/api/trials", json={"duration_s": 0.3, "record": False}).json()
        cancelled = c.get(f"/api/tune/{job['id']}").json()
        assert cancelled["status"] == "cancelled" and "a trial started" in cancelled["message"]
        wait_status(c, trial["id"])
        job = c.post("/api/tune", json={**SMALL, "budget": 2000}).json()
        out = c.post(f"/api/tune/{job['id']}/cancel").json()
        assert out["status"] == "cancelled"
        assert c.get("/api/tune/nope").status_code == 404
        bad = c.post("/api/tune", json={**SMALL, "budget": 1})
        assert bad.status_code == 422 and "budget" in bad.json()["message"]
        wait_until(lambda: c.post("/api/trials", json={"duration_s": 0.1, "record": False})
                   .status_code == 201, 30, "the robot free again")  # fmt: skip
