"""The REST API against a real `vgc serve` on loopback."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.server.conftest import settle, start_server, stop_server, wait_status, wait_trial_time
from vgc_core.recording import Recording


@pytest.fixture
def server(module_server):
    """The tests here share one server; each leaves it idle (``settle``)."""
    yield module_server
    settle(module_server)


def test_health_robot_and_openapi(server):
    with server.client() as c:
        assert c.get("/api/health").json()["status"] == "ok"
        robot = c.get("/api/robot").json()
        assert robot["state"] == "idle" and robot["geometry"]["platforms_per_module"] == 3
        paths = c.get("/openapi.json").json()["paths"]
        for p in ("/api/trials", "/api/estop", "/api/recordings", "/api/compare",
                  "/api/sensitivity", "/api/workspace"):  # fmt: skip
            assert p in paths, p


def test_a_trial_runs_to_completion_and_its_recording_appears(server):
    with server.client() as c:
        r = c.post("/api/trials", json={"path": {"kind": "circle"}, "controller": "vg",
                                        "duration_s": 1.5})  # fmt: skip
        assert r.status_code == 201, r.text
        trial = r.json()
        assert trial["status"] == "running" and trial["recording"]
        busy = c.get("/api/robot").json()
        assert busy["state"] == "running" and busy["trial_id"] == trial["id"]
        done = wait_status(c, trial["id"])
        assert done["status"] == "completed" and done["result"]["steps"] == 1500
        assert done["progress"] == 1.0
        names = [rec["name"] for rec in c.get("/api/recordings").json()]
        assert trial["recording"] in names
        detail = c.get(f"/api/recordings/{trial['recording']}").json()
        assert (
            detail["summary"]["status"] == "completed" and detail["metadata"]["controller"] == "vg"
        )
        blob = c.get(f"/api/recordings/{trial['recording']}/download")
        assert blob.status_code == 200 and blob.content[:8] == b"\x89MCAP0\r\n"
    rec = Recording.open(server.recordings / trial["recording"])
    assert rec.status == "completed" and len(rec.state()) == 1500
    assert rec.summary().mean_S == done["result"]["mean_S"]


def test_a_second_trial_is_refused_with_the_running_one_named(server):
    with server.client() as c:
        first = c.post("/api/trials", json={"duration_s": 3.0}).json()
        second = c.post("/api/trials", json={"duration_s": 1.0})
        assert second.status_code == 409
        body = second.json()
        assert body["error"] == "trial_running" and body["trial_id"] == first["id"]
        stopped = c.post(f"/api/trials/{first['id']}/stop").json()
        assert stopped["status"] in ("stopping", "stopped")
        assert wait_status(c, first["id"])["status"] == "stopped"


def test_emergency_stop_mid_trial_aborts_and_keeps_the_recording(server):
    with server.client() as c:
        trial = c.post("/api/trials", json={"path": {"kind": "spiral"}, "duration_s": 10}).json()
        wait_trial_time(c, trial["id"], 0.5)
        r = c.post("/api/estop")
        assert r.status_code == 200 and r.json()["trial"]["id"] == trial["id"]
        assert r.json()["outputs_zeroed"] is True
        assert r.json()["requested_ns"] <= r.json()["received_ns"] <= r.json()["zeroed_ns"]
        done = wait_status(c, trial["id"])
        assert done["status"] == "aborted" and done["result"]["reason"] == "emergency stop"
        assert 0 < done["result"]["steps"] < 10_000
        assert c.post("/api/estop").json()["trial"] is None  # nothing running: still fine
    rec = Recording.open(server.recordings / trial["recording"])
    assert rec.status == "aborted" and len(rec.state()) == done["result"]["steps"]


def test_bad_inputs_get_4xx_with_sentences_never_500(server):
    bad = [
        ({"gains": {"kp": -1}, "controller": "pid"}, 422, "kp"),
        ({"gains": {"kp": 5}, "controller": "vg"}, 422, "kp"),
        ({"rate_hz": 0}, 422, "rate_hz"),
        ({"duration_s": 1e9}, 422, "duration_s"),
        ({"path": {"kind": "circle", "radius_m": 5}}, 422, "radius_m"),
        ({"path": {"kind": "banana"}}, 422, "kind"),
        ({"path": {"kind": "waypoints", "points_m": [[0.05, 0, 0.86], [0.05, 0, 1.5]]}}, 422,
         "path refused"),
        ({"surprise": 1}, 422, "surprise"),
    ]  # fmt: skip
    with server.client() as c:
        for body, status, word in bad:
            r = c.post("/api/trials", json=body)
            assert r.status_code == status, (body, r.text)
            assert word in r.json()["message"], (body, r.json())
        nan = c.post("/api/trials", content=b'{"duration_s": NaN}',
                     headers={"content-type": "application/json"})  # fmt: skip
        assert nan.status_code == 422 and "finite" in nan.json()["message"]
        broken = c.post(
            "/api/trials", content=b"{oops", headers={"content-type": "application/json"}
        )
        assert broken.status_code == 422 and "not valid JSON" in broken.json()["message"]
        assert c.get("/api/recordings/nope.mcap").status_code == 404
        assert c.get("/api/recordings/..%2Fsecret.mcap").status_code == 404
        assert c.get("/api/trials/none").status_code == 404
        assert c.get("/api/sensitivity", params={"config": [0, 0, 0]}).status_code == 422
        assert (
            c.get("/api/sensitivity", params={"config": [0] * 4, "direction": "w"}).status_code
            == 422
        )
        assert c.get("/api/robot").json()["state"] == "idle"  # nothing moved


def test_compare_sensitivity_and_workspace(server):
    with server.client() as c:
        names = []
        for kind in ("pid", "vg"):
            t = c.post("/api/trials", json={"controller": kind, "duration_s": 1.0}).json()
            wait_status(c, t["id"])
            names.append(t["recording"])
        cmp = c.get("/api/compare", params={"a": names[0], "b": names[1]}).json()
        a, b = cmp["a"]["mean_S"], cmp["b"]["mean_S"]
        assert abs(cmp["mean_S_reduction_percent"] - 100 * (a - b) / a) < 1e-9
        png = c.get("/api/compare.png", params={"a": names[0], "b": names[1]})
        assert png.headers["content-type"] == "image/png" and png.content[:4] == b"\x89PNG"
        s = c.get("/api/sensitivity", params={"config": [0, 0, 0, 0], "direction": "z"}).json()
        assert s["lambda_norm"] == 0.0
        w = c.get("/api/workspace", params={"direction": "x", "points": 5}).json()
        assert len(w["tips"]) == 25 and min(w["lambda_norm"]) > 0
        assert c.delete(f"/api/recordings/{names[0]}").status_code == 204
        assert c.get(f"/api/recordings/{names[0]}").status_code == 404


def test_token_rules(tmp_path):
    server = start_server(tmp_path, env={"VGC_TOKEN": "s3cret-token"})
    try:
        with server.client() as anon, server.client("s3cret-token") as auth:
            r = anon.post("/api/trials", json={"duration_s": 0.5})
            assert r.status_code == 401 and "token" in r.json()["message"]
            wrong = httpx_post(server, "wrong-token-x")
            assert wrong == 401
            assert anon.get("/api/trials").status_code == 200  # read-only views are open
            assert anon.get("/api/recordings").status_code == 200
            # Every request but reads needs it, heavy read-only computations included.
            assert anon.post("/api/plan", json={}).status_code == 401
            t = auth.post("/api/trials", json={"duration_s": 0.5})
            assert t.status_code == 201
            assert anon.post("/api/estop").status_code == 200  # never refused
            wait_status(auth, t.json()["id"])
            name = t.json()["recording"]
            assert anon.delete(f"/api/recordings/{name}").status_code == 401
            assert auth.delete(f"/api/recordings/{name}").status_code == 204
    finally:
        stop_server(server)


def httpx_post(server, token: str) -> int:
    with server.client(token) as c:
        return c.post("/api/trials", json={"duration_s": 0.5}).status_code


def test_refuses_to_bind_beyond_loopback_without_a_token():
    out = subprocess.run([sys.executable, "-m", "vgc_cli", "serve", "--host", "0.0.0.0"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 2 and "token" in out.stderr and "loopback" in out.stderr


def test_openapi_documents_the_error_bodies(server):
    with server.client() as c:
        spec = c.get("/openapi.json").json()
    post = spec["paths"]["/api/trials"]["post"]["responses"]
    for code in ("401", "409", "422", "507"):
        assert code in post
    assert "ErrorBody" in json.dumps(spec["components"]["schemas"])


def test_damaged_files_and_odd_requests_get_error_bodies_not_500(server):
    server.recordings.mkdir(parents=True, exist_ok=True)
    (server.recordings / "short.mcap").write_bytes(b"\x89MCAP0\r\n")  # the magic and nothing
    with server.client() as c:
        t = c.post("/api/trials", json={"duration_s": 0.5}).json()
        wait_status(c, t["id"])
        good = t["recording"]
        full = (server.recordings / good).read_bytes()
        (server.recordings / "cut.mcap").write_bytes(full[:3000])
        listed = {r["name"]: r["status"] for r in c.get("/api/recordings").json()}
        assert listed[good] == "completed" and "short.mcap" in listed
        for a, b in ((good, "cut.mcap"), ("cut.mcap", good), ("short.mcap", good)):
            for route in ("/api/compare", "/api/compare.png"):
                r = c.get(route, params={"a": a, "b": b})
                assert r.status_code == 422, (route, a, b, r.text)
                bad = b if a == good else a
                assert bad in r.json()["message"]
        odd = [
            c.post("/api/trials", content=b"\xff", headers={"content-type": "application/json"}),
            c.get("/api/recordings/a%2Fb"),
            c.get("/api/no-such-route"),
            c.post("/api/trials", json={"duration_s": True}),
            c.post("/api/trials", json={"rate_hz": "1000"}),
            c.get("/api/sensitivity", params={"config": [0] * 4, "direction": "1e308,1e308,0"}),
            c.get("/api/workspace", params={"points": 41, "plane": "all"}),
            c.post("/api/trials", json={"duration_s": 3600, "rate_hz": 10000}),
        ]
        for r in odd:
            assert 400 <= r.status_code < 500, r.text
            body = r.json()
            assert set(body) >= {"error", "message"}, body
        assert c.get("/api/robot").json()["state"] == "idle"
        junk = c.get("/api/recordings/short.mcap")
        assert junk.status_code == 422 and str(server.recordings) not in junk.json()["message"]
        assert "short.mcap" in junk.json()["message"]
