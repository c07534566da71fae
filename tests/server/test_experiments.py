"""Experiments against a real `vgc serve`: a grid runs to a summary with intervals and
verdicts, its tables read back, pause/resume/cancel, the emergency stop pauses it,
trials by hand are refused while it owns the robot, and a SIGKILL mid-experiment leaves
it interrupted with its finished runs, to be resumed after the restart."""

from __future__ import annotations

import csv
import io
import json
import os
import signal

import httpx
import pyarrow.parquet as pq
import pytest

from tests.waiting import wait_until
from vgc_core.recording import Recording

from .conftest import settle, start_server, stop_server, wait_status

GRID = {"paths": ["circle", "line"], "controllers": ["pid", "vg"], "duration_s": 1.5}
FAST = {"paths": ["step"], "controllers": ["pid", "vg"], "duration_s": 0.4}


@pytest.fixture
def server(module_server):
    yield module_server
    with module_server.client() as c:  # nothing of one test's experiment left running
        for e in c.get("/api/experiments").json():
            if e["status"] in ("queued", "running", "paused", "interrupted"):
                c.post(f"/api/experiments/{e['id']}/cancel")
        wait_until(lambda: c.get("/api/robot").json()["trial_id"] is None, 60, "robot free")
    settle(module_server)


def wait_experiment(c: httpx.Client, eid: str, statuses, timeout: float = 120.0) -> dict:
    def reached():
        e = c.get(f"/api/experiments/{eid}").json()
        return e if e["status"] in statuses else None

    return wait_until(reached, timeout, f"experiment {eid} reaching {statuses}")


def test_a_grid_runs_to_a_summary_with_intervals_and_verdicts(server):
    body = {"name": "paths x controllers", "grid": GRID, "repeats": 3, "seed": 7}
    with server.client() as c:
        r = c.post("/api/experiments", json=body)
        assert r.status_code == 201, r.text
        e = r.json()
        assert (e["runs"], e["status"]) == (12, "queued") or e["status"] == "running"
        e = wait_experiment(c, e["id"], ("completed",), timeout=180)
        assert e["done"] == 12 and e["progress"] == 1.0
        assert all(t["status"] == "completed" for t in e["trials"])
        summary = e["summary"]
        assert [x["label"] for x in summary["conditions"]] == [
            "PID circle paper", "VG circle paper", "PID line paper", "VG line paper"]  # fmt: skip
        for cond in summary["conditions"]:
            low, high = cond["mean_S"]["ci95"]
            assert cond["mean_S"]["n"] == 3 and low < cond["mean_S"]["mean"] < high
            assert cond["rms_error_m"]["n"] == 3 and cond["mean_S_osc"]["n"] == 3
        # The default noise makes repeats differ (no zero-width interval); Table 2's VG
        # gains are stiffer than its PID's, which the summary says for both paths.
        assert not any("zero width" in w for w in summary["warnings"])
        assert len([w for w in summary["warnings"] if "stiffness" in w]) == 2
        verdicts = {(x["a_label"], x["b_label"]): x["verdict"] for x in summary["comparisons"]}
        assert set(verdicts) == {("PID circle paper", "VG circle paper"),
                                 ("PID line paper", "VG line paper")}  # fmt: skip
        for verdict in verdicts.values():
            assert verdict.startswith(("VG lower: ", "VG higher: ", "no difference resolved"))
        # Each trial is recorded as usual and tagged with the experiment and condition.
        trial = e["trials"][0]
        with Recording.open(server.recordings / trial["recording"]) as rec:
            labels = rec.labels
            plant = json.loads(rec.metadata["plant"])["plant"]
        assert labels["experiment"] == e["id"] and labels["condition"] == trial["label"]
        assert int(labels["noise_seed"]) == trial["seed"] == plant["seed"]
        assert plant["disturbance_n"] == 1.0  # the typical noise, on the simulator

        # The results as CSV and Parquet: one row per trial, in run order, SI units.
        csv_text = c.get(f"/api/experiments/{e['id']}/results.csv")
        assert csv_text.headers["content-type"].startswith("text/csv")
        rows = list(csv.DictReader(io.StringIO(csv_text.text)))
        assert [int(row["run"]) for row in rows] == list(range(12))
        assert {"mean_S_m2", "mean_S_osc_m2", "rms_error_m", "max_error_m", "noise_seed",
                "recording", "label", "status"} <= set(rows[0])  # fmt: skip
        by_run = {t["index"]: t for t in e["trials"]}
        for row in rows:
            t = by_run[int(row["run"])]
            assert row["label"] == t["label"] and row["recording"] == t["recording"]
            assert float(row["mean_S_m2"]) == t["scores"]["mean_S"]
        table = pq.read_table(io.BytesIO(c.get(f"/api/experiments/{e['id']}/results.parquet")
                                         .content)).to_pydict()  # fmt: skip
        assert table["run"] == list(range(12))
        assert table["mean_S_m2"] == [float(row["mean_S_m2"]) for row in rows]
        listed = c.get("/api/experiments").json()
        assert any(x["id"] == e["id"] and "trials" not in x for x in listed)


def test_the_randomised_order_is_reproducible_and_not_the_listed_one(server):
    body = {"name": "order", "grid": GRID, "repeats": 4, "seed": 3}
    with server.client() as c:
        a = c.post("/api/experiments/preview", json=body).json()
        b = c.post("/api/experiments/preview", json=body).json()
        listed = c.post("/api/experiments/preview", json={**body, "order": "as_listed"}).json()
        other = c.post("/api/experiments/preview", json={**body, "seed": 4}).json()
    assert a["order"] == b["order"] and a["order"] != listed["order"] != other["order"]
    assert listed["order"] == listed["conditions"] * 4
    assert sorted(a["order"]) == sorted(listed["order"])
    assert (a["runs"], a["duration_s"]) == (16, pytest.approx(16 * 1.5))
    assert a["comparisons"] == [["PID circle paper", "VG circle paper"],
                                ["PID line paper", "VG line paper"]]  # fmt: skip


def test_a_trial_by_hand_is_refused_while_an_experiment_owns_the_robot(server):
    with server.client() as c:
        e = c.post("/api/experiments", json={"name": "busy", "grid": FAST, "repeats": 3}).json()
        wait_experiment(c, e["id"], ("running",))
        r = c.post("/api/trials", json={"path": {"kind": "circle"}})
        assert r.status_code == 409
        assert r.json()["error"] == "experiment_running" and r.json()["experiment_id"] == e["id"]
        assert "pause or cancel it first" in r.json()["message"]
        c.post(f"/api/experiments/{e['id']}/cancel")


def test_pause_holds_after_the_current_trial_resume_finishes_and_cancel_skips(server):
    with server.client() as c:
        e = c.post("/api/experiments", json={"name": "p", "grid": FAST, "repeats": 3}).json()
        eid = e["id"]
        wait_experiment(c, eid, ("running",))
        paused = c.post(f"/api/experiments/{eid}/pause").json()
        assert paused["status"] == "paused"
        # Paused, it no longer owns the robot: a trial by hand meets only the one running.
        early = c.post("/api/trials", json={"path": {"kind": "step"}, "duration_s": 0.2})
        assert early.status_code in (201, 409), early.text
        if early.status_code == 409:
            assert early.json()["error"] == "trial_running", early.json()
        else:  # the experiment's trial had just ended
            wait_status(c, early.json()["id"])
        wait_until(lambda: c.get("/api/robot").json()["trial_id"] is None, 30, "trial done")
        held = c.get(f"/api/experiments/{eid}").json()
        assert held["status"] == "paused" and held["done"] < 6
        assert all(t["status"] in ("completed", "pending") for t in held["trials"])
        # While paused a trial by hand may run (the robot is free).
        trial = c.post("/api/trials", json={"path": {"kind": "step"}, "duration_s": 0.2}).json()
        wait_status(c, trial["id"])
        assert c.post(f"/api/experiments/{eid}/pause").status_code == 409
        c.post(f"/api/experiments/{eid}/resume")
        done = wait_experiment(c, eid, ("completed",))
        assert done["done"] == 6 and all(t["status"] == "completed" for t in done["trials"])
        assert c.post(f"/api/experiments/{eid}/resume").status_code == 409

        e2 = c.post("/api/experiments", json={"name": "c", "grid": FAST, "repeats": 3}).json()
        wait_experiment(c, e2["id"], ("running",))
        cancelled = c.post(f"/api/experiments/{e2['id']}/cancel").json()
        assert cancelled["status"] == "cancelled"
        final = wait_until(
            lambda: (x := c.get(f"/api/experiments/{e2['id']}").json())["current"] is None and x,
            30, "the cancelled experiment's trial ending",
        )  # fmt: skip
        statuses = [t["status"] for t in final["trials"]]
        assert "skipped" in statuses and "pending" not in statuses and "running" not in statuses
        assert c.post(f"/api/experiments/{e2['id']}/cancel").status_code == 409


def test_the_emergency_stop_aborts_the_trial_and_pauses_the_experiment(server):
    with server.client() as c:
        body = {"name": "estop", "grid": {**FAST, "duration_s": 3.0}, "repeats": 2}
        e = c.post("/api/experiments", json=body).json()
        e = wait_experiment(c, e["id"], ("running",))
        current = wait_until(lambda: c.get(f"/api/experiments/{e['id']}").json()["current"],
                             30, "a current trial")  # fmt: skip
        wait_until(lambda: current["trial_id"] or c.get(f"/api/experiments/{e['id']}")
                   .json()["current"]["trial_id"], 30, "its trial id")  # fmt: skip
        assert httpx.post(server.url + "/api/estop").json()["outputs_zeroed"]
        paused = wait_experiment(c, e["id"], ("paused",), timeout=30)
        assert "emergency stop" in paused["message"]
        aborted = [t for t in paused["trials"] if t["status"] == "aborted"]
        assert len(aborted) == 1 and aborted[0]["reason"] == "emergency stop"
        assert c.get("/api/robot").json()["trial_id"] is None  # nothing runs after it
        resumed = c.post(f"/api/experiments/{e['id']}/resume").json()
        assert resumed["earlier"][0]["reason"] == "emergency stop"  # the attempt is kept
        assert [t["status"] for t in resumed["trials"]].count("aborted") == 0
        c.post(f"/api/experiments/{e['id']}/cancel")


@pytest.mark.parametrize("body,says", [
    ({"name": "x", "repeats": 3}, "exactly one"),
    ({"name": "x", "grid": FAST, "conditions": [{"trial": {}}]}, "exactly one"),
    ({"name": "x", "grid": {**FAST, "paths": ["nowhere"]}}, "grid.paths"),
    ({"name": "x", "grid": FAST, "repeats": 0}, "repeats"),
    ({"name": "x", "grid": FAST, "order": "shuffled"}, "order"),
    ({"name": "x", "grid": FAST, "noise": "loud"}, "noise"),
    ({"name": "x", "grid": FAST, "repeats": 100,
      "conditions": None}, "repeats"),
    ({"name": "x", "conditions": [{"label": "a", "trial": {}}, {"label": "a", "trial": {}}]},
     "labels that differ"),
    ({"name": "x", "conditions": [{"trial": {"controller": "pid", "gains": {"k1": 1.0}}}]},
     "k1"),
])  # fmt: skip
def test_a_bad_experiment_is_refused_with_what_is_wrong(server, body, says):
    if body.get("conditions", 1) is None:  # 100 repeats x 21 conditions: over the run limit
        body = {"name": "x", "repeats": 100, "conditions": [
            {"label": str(i), "trial": {"duration_s": 0.1}} for i in range(21)]}  # fmt: skip
    with server.client() as c:
        before = len(c.get("/api/experiments").json())
        r = c.post("/api/experiments", json=body)
        assert r.status_code == 422, r.text
        assert says in r.json()["message"]
        assert len(c.get("/api/experiments").json()) == before  # nothing was queued
        assert c.get("/api/experiments/nope").status_code == 404


def test_a_sigkill_mid_experiment_leaves_it_interrupted_and_resume_completes_it(tmp_path):
    s = start_server(tmp_path)
    try:
        with s.client() as c:
            body = {"name": "crash", "grid": FAST, "repeats": 3, "seed": 2}
            eid = c.post("/api/experiments", json=body).json()["id"]
            wait_until(lambda: c.get(f"/api/experiments/{eid}").json()["done"] >= 2, 60,
                       "two finished runs")  # fmt: skip
            before = c.get(f"/api/experiments/{eid}").json()
        os.kill(s.proc.pid, signal.SIGKILL)
        s.proc.wait(10)
    finally:
        stop_server(s)
    finished = {t["index"]: t for t in before["trials"] if t["status"] == "completed"}
    s = start_server(tmp_path)  # the same recordings folder
    try:
        with s.client() as c:
            e = c.get(f"/api/experiments/{eid}").json()
            assert e["status"] == "interrupted" and "restart" in e["message"]
            kept = {t["index"]: t for t in e["trials"] if t["status"] == "completed"}
            assert set(finished) <= set(kept)  # what had finished is kept, with its scores
            for i, t in finished.items():
                assert kept[i]["scores"] == t["scores"] and kept[i]["recording"] == t["recording"]
            assert c.get("/api/robot").json()["trial_id"] is None  # nothing moved by itself
            c.post(f"/api/experiments/{eid}/resume")
            done = wait_experiment(c, eid, ("completed",))
            assert done["done"] == 6 and all(t["status"] == "completed" for t in done["trials"])
            for i, t in finished.items():  # the finished runs were not run again
                assert {x["index"]: x for x in done["trials"]}[i]["trial_id"] == t["trial_id"]
    finally:
        stop_server(s)


ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]


def test_the_client_and_the_example_run_an_experiment_to_its_verdicts(server):
    from server.client import Lab, LabError

    with Lab(server.url) as lab:
        e = lab.experiment("client", grid=FAST, repeats=3, seed=5)
        assert e["status"] in ("queued", "running") and e["runs"] == 6
        done = lab.wait(e["id"], timeout=120)  # an experiment's id: waits for it
        assert done["status"] == "completed" and len(done["summary"]["comparisons"]) == 1
        rows = lab.experiment_results(e["id"]).decode().splitlines()
        assert len(rows) == 7 and rows[0].startswith("run,repeat,condition,label")
        with pytest.raises(LabError) as err:
            lab.resume_experiment(e["id"])
        assert err.value.code == "experiment_conflict" and err.value.status == 409
    out = __import__("subprocess").run(
        [__import__("sys").executable, str(ROOT / "examples" / "experiment_verdicts.py"),
         "--url", server.url, "--duration", "0.6", "--repeats", "3"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert [line.split()[0:3] for line in lines[:4]] == [
        ["PID", "circle", "matched"], ["VG", "circle", "matched"],
        ["PID", "line", "matched"], ["VG", "line", "matched"]]  # fmt: skip
    assert all(" n=3 " in line and "mean S -" not in line for line in lines[:4])
    verdicts = lines[4:6]
    assert verdicts[0].startswith("VG circle matched vs PID circle matched: ")
    assert verdicts[1].startswith("VG line matched vs PID line matched: ")
    for v in verdicts:
        assert any(w in v for w in ("VG lower: ", "VG higher: ", "no difference resolved"))


def test_vgc_experiment_run_on_a_server_follows_it_and_reports(server, tmp_path):
    import subprocess
    import sys

    f = tmp_path / "exp.json"
    f.write_text(json.dumps({"name": "cli", "grid": FAST, "repeats": 3}))
    out = subprocess.run([sys.executable, "-m", "vgc_cli", "experiment", "run", str(f),
                          "--server", server.url, "--json"],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)  # fmt: skip
    assert out.returncode == 0, out.stderr
    e = json.loads(out.stdout)
    assert e["status"] == "completed" and e["summary"]["done"] == 6
    report = subprocess.run([sys.executable, "-m", "vgc_cli", "experiment", "report", e["id"],
                             "--server", server.url], capture_output=True, text=True,
                            timeout=120, cwd=ROOT)  # fmt: skip
    assert report.returncode == 0, report.stderr
    assert "VG step paper vs PID step paper:" in report.stdout
    assert "per condition (mean [95 % CI]" in report.stdout
