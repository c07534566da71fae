"""The endpoints behind the dashboard: defaults, CSV waypoints, plan preview, plot series,
the comparison as CSV, and the static dashboard itself."""

from __future__ import annotations

import csv
import io
import math

import pytest

from tests.server.conftest import settle, wait_status
from vgc_core.defaults import PAPER_GAINS


@pytest.fixture
def server(module_server):
    """The tests here share one server; each leaves it idle (``settle``)."""
    yield module_server
    settle(module_server)


def test_defaults_are_the_papers_table_2_and_the_servers_limits(server):
    with server.client() as c:
        d = c.get("/api/defaults").json()
    circle = d["paths"]["circle"]
    pid, vg = PAPER_GAINS["circle"]
    assert (
        circle["pid"]
        == {"kp": pid.kp, "ki": pid.ki, "kd": pid.kd}
        == {"kp": 180.0, "ki": 19.0, "kd": 2.3}
    )
    assert circle["vg"] == {"k1": vg.k1, "ki": vg.ki, "k2": vg.k2}
    assert circle["path"]["radius_m"] == pytest.approx(0.08)
    assert d["paths"]["waypoints"]["path"] is None
    assert d["limits"]["rate_hz"] == [10.0, 10000.0] and d["limits"]["duration_s"][1] == 3600.0


def test_csv_waypoints_parse_or_say_which_line_is_wrong(server):
    with server.client() as c:
        ok = c.post("/api/waypoints/parse", content="t,x,y,z\n0,0,0,0.86\n2,0.01,0,0.86\n")
        assert ok.status_code == 200
        assert ok.json() == {"points_m": [[0, 0, 0.86], [0.01, 0, 0.86]], "times_s": [0, 2],
                             "count": 2}  # fmt: skip
        for text, words in (("x,y,z\n0,0,0.86\n0,0,oops\n", "line 3"),
                            ("a,b,c\n1,2,3\n", "header"),
                            ("x,y,z\n0,0,0.86\n", "at least 2 points"),
                            ("t,x,y,z\n1,0,0,0.86\n0,0.01,0,0.86\n", "increase")):  # fmt: skip
            r = c.post("/api/waypoints/parse", content=text)
            assert r.status_code == 422 and words in r.json()["message"], (text, r.json())
        big = c.post("/api/waypoints/parse", content="x,y,z\n" + "0,0,0.86\n" * 190_000)
        assert big.status_code == 422 and "at most 1,500,000 bytes" in big.json()["message"]
        huge = c.post("/api/waypoints/parse", content="x,y,z\n" + "0,0,0.86\n" * 700_000)
        assert huge.status_code == 413 and "at most 2,000,000 bytes" in huge.json()["message"]


def test_plan_preview_draws_the_path_or_refuses_it_before_anything_moves(server):
    with server.client() as c:
        before = c.get("/api/trials").json()
        ok = c.post("/api/plan", json={"path": {"kind": "circle", "radius_m": 0.05},
                                       "duration_s": 4}).json()  # fmt: skip
        pts = ok["x_desired"]
        assert ok["steps"] == 4000 and len(pts) <= 1001
        for k in (0, 1):  # a 50 mm circle: 100 mm across in x and in y
            span = max(p[k] for p in pts) - min(p[k] for p in pts)
            assert span == pytest.approx(0.1, abs=2e-3)
        assert ok["length_m"] > 2 * math.pi * 0.05 * 0.95
        far = c.post("/api/plan", json={"path": {"kind": "circle", "radius_m": 0.4}})
        assert far.status_code == 422 and far.json()["error"] == "unreachable_path"
        gains = c.post("/api/plan", json={"controller": "pid", "gains": {"kp": -1}})
        assert gains.status_code == 422 and "kp" in gains.json()["message"]
        assert c.get("/api/robot").json()["state"] == "idle"  # nothing ran
        assert c.get("/api/trials").json() == before  # a preview starts no trial


def test_series_and_compare_csv_carry_the_numbers_of_vgc_compare(server):
    with server.client() as c:
        names = []
        for controller in ("pid", "vg"):
            t = c.post("/api/trials", json={"controller": controller, "duration_s": 1.5}).json()
            names.append(wait_status(c, t["id"])["recording"])
        full = c.get(f"/api/recordings/{names[0]}/series?points=100000").json()
        small = c.get(f"/api/recordings/{names[0]}/series?points=100").json()
        compare = c.get(f"/api/compare?a={names[0]}&b={names[1]}").json()
        table = c.get(f"/api/compare.csv?a={names[0]}&b={names[1]}")
        bad = c.get(f"/api/recordings/{names[0]}/series?points=5")
    assert len(full["t"]) == 1500 and len(small["t"]) <= 100 and len(small["S"]) <= 100
    assert full["stats"]["mean_S"] == compare["a"]["mean_S"]
    defined = [s for s in full["S"] if s is not None]
    assert sum(defined) / len(defined) == pytest.approx(compare["a"]["mean_S"], rel=1e-12)
    assert max(full["error_m"]) == pytest.approx(compare["a"]["max_error_m"], rel=1e-12)
    rows = {r[0]: r[1:] for r in csv.reader(io.StringIO(table.text))}
    assert table.headers["content-type"].startswith("text/csv")
    assert float(rows["mean_S_reduction_percent"][1]) == pytest.approx(
        compare["mean_S_reduction_percent"]
    )
    assert rows["name"] == names and float(rows["rms_error_m"][1]) == compare["b"]["rms_error_m"]
    assert bad.status_code == 422 and "points" in bad.json()["message"]
    osc = [s for s in full["S_osc"] if s is not None]
    assert len(full["S_osc"]) == len(full["S"])
    assert sum(osc) / len(osc) == pytest.approx(compare["a"]["mean_S_osc"], rel=1e-12)
    assert float(rows["gain_ratio_kp"][1]) == pytest.approx(compare["gain_ratio"]["kp"])
    assert rows["kp_mean"] == [repr(compare["a"]["kp"]["mean"]), repr(compare["b"]["kp"]["mean"])]
    assert [r for r in csv.reader(io.StringIO(table.text)) if r[0] == "warning"] == [
        ["warning", "", w] for w in compare["warnings"]
    ]


def test_the_control_trial_of_a_vg_recording_is_a_pid_at_its_mean_gains(server):
    """One click in the compare view: the PID that differs from a VG trial only in not
    varying its gains; compared with it, the VG trial shows no stiffness caveat."""
    with server.client() as c:
        t = c.post("/api/trials", json={"controller": "vg", "duration_s": 1.5}).json()
        vg = wait_status(c, t["id"])["recording"]
        body = c.get(f"/api/recordings/{vg}/control-trial").json()
        stats = c.get(f"/api/recordings/{vg}/series?points=10").json()["stats"]
        assert body["controller"] == "pid" and body["path"]["kind"] == "circle"
        assert (
            body["gains"]["kp"] == stats["kp"]["mean"]
            and body["gains"]["kd"] == stats["kd"]["mean"]
        )
        assert body["duration_s"] == 1.5 and body["rate_hz"] == 1000.0
        pid = wait_status(c, c.post("/api/trials", json=body).json()["id"])
        assert pid["result"]["kp"]["min"] == pid["result"]["kp"]["max"] == body["gains"]["kp"]
        compare = c.get(f"/api/compare?a={pid['recording']}&b={vg}").json()
        missing = c.get("/api/recordings/nothing.mcap/control-trial")
    assert compare["gain_ratio"]["kp"] == pytest.approx(1.0, abs=1e-9)
    assert compare["gain_ratio"]["kd"] == pytest.approx(1.0, abs=1e-9)
    assert not any("stiffness" in w for w in compare["warnings"])
    assert compare["headline"]["sentence"].startswith("VG's mean S is")
    assert missing.status_code == 404


def test_the_dashboard_is_served_at_the_root_and_api_404s_stay_json(server):
    with server.client() as c:
        page = c.get("/")
        script = c.get("/app.js")
        missing = c.get("/api/nothing-here")
    assert page.status_code == 200 and "EMERGENCY STOP" in page.text
    assert page.headers["cache-control"] == "no-cache"
    assert script.status_code == 200 and "javascript" in script.headers["content-type"]
    assert "https://" not in page.text and "http://" not in page.text  # nothing from a CDN
    assert missing.status_code == 404 and missing.json()["error"] == "http_404"
