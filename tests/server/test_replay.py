"""Replay through the API against a real server: one or two recordings in the 3-D scene,
scrubbing, play/speed, and the rules that keep it apart from the live robot."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.server.conftest import start_server, stop_server, wait_status
from tests.waiting import wait_until


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    server = start_server(tmp_path_factory.mktemp("replay"))
    with server.client() as c:
        names = []
        for controller in ("pid", "vg"):
            trial = c.post("/api/trials", json={"controller": controller, "duration_s": 2}).json()
            names.append(wait_status(c, trial["id"])["recording"])
    server.names = names
    yield server
    stop_server(server)


def scene_after_frame(c) -> dict:
    """The scene once two frames have been drawn after the caller's change (one may
    have been under way when it was made)."""
    first = c.get("/api/scene").json()["frames_rendered"]
    return wait_until(lambda: (s := c.get("/api/scene").json())["frames_rendered"] >= first + 2
                      and s, 10, "two scene frames")  # fmt: skip


def _replay_t(c) -> tuple[float, float, float]:
    """The replay clock, with the wall clock just before and just after reading it."""
    before = time.monotonic()
    t = c.get("/api/replay").json()["t"]
    return before, t, time.monotonic()


def test_one_recording_replays_at_the_time_asked_with_its_numbers(lab):
    with lab.client() as c:
        pid = lab.names[0]
        state = c.post("/api/replay", json={"recordings": [pid], "t": 1.0}).json()
        assert state["active"] and state["t"] == 1.0 and state["duration_s"] == pytest.approx(2.0)
        scene = scene_after_frame(c)
        assert "replay" in scene["status"] and "t = 1.00 / 2.00 s" in scene["status"]
        assert not scene["ghost"]["visible"]
        series = c.get(f"/api/recordings/{pid}/series?points=100000").json()
        i = series["t"].index(pytest.approx(1.0))
        # The arm's tip is where the recording says the tip was at t = 1 s (the scene
        # draws the arm from the recorded configuration, read through the index).
        assert np.allclose(scene["tip"], series["x_actual"][i], atol=1e-6)
        # ...and the trail ends there.
        assert scene["nodes"]["trail_segments"] == pytest.approx(100, abs=2)  # 1 s at 100 Hz
        c.patch("/api/replay", json={"t": 2.0})
        end = scene_after_frame(c)
        assert np.allclose(end["tip"], series["x_actual"][-1], atol=1e-6)
        assert end["nodes"]["trail_segments"] > 190


def test_play_at_a_speed_moves_the_clock_and_stops_at_the_end(lab):
    with lab.client() as c:
        c.post("/api/replay", json={"recordings": [lab.names[0]]})
        c.patch("/api/replay", json={"speed": 2.0, "playing": True})
        a0, t1, a1 = _replay_t(c)
        wait_until(lambda: c.get("/api/replay").json()["t"] >= t1 + 0.6, 10, "0.6 s of replay")
        b0, t2, b1 = _replay_t(c)
        # Twice the wall clock between the two readings, whatever the machine's load:
        # the wall time between them lies within [b0 - a1, b1 - a0]; a frame's step
        # (1/30 s of wall) of slack on each side.
        frame = 2.0 / 30
        assert 2.0 * (b0 - a1) - frame <= t2 - t1 <= 2.0 * (b1 - a0) + frame
        done = wait_until(lambda: not (r := c.get("/api/replay").json())["playing"] and r,
                          10, "the replay's end")  # fmt: skip
        assert done["t"] == pytest.approx(2.0)
        again = c.patch("/api/replay", json={"playing": True}).json()
        assert again["playing"] and again["t"] < 0.5  # play at the end starts over


def test_two_recordings_share_one_timeline_the_second_as_a_ghost(lab):
    with lab.client() as c:
        c.post("/api/replay", json={"recordings": lab.names, "t": 1.5})
        scene = scene_after_frame(c)
        assert scene["ghost"]["visible"] and scene["ghost"]["trail_segments"] > 100
        vg = c.get(f"/api/recordings/{lab.names[1]}/series?points=100000").json()
        i = vg["t"].index(pytest.approx(1.5))
        assert np.allclose(scene["ghost"]["tip"], vg["x_actual"][i], atol=1e-6)
        assert not np.allclose(scene["ghost"]["tip"], scene["tip"], atol=1e-5)
        c.delete("/api/replay")
        assert not scene_after_frame(c)["ghost"]["visible"]
        assert c.get("/api/replay").json() == {"active": False}


def test_bad_replay_requests_get_a_clear_4xx(lab):
    with lab.client() as c:
        r = c.post("/api/replay", json={"recordings": ["nope.mcap"]})
        assert r.status_code == 404 and "nope.mcap" in r.json()["message"]
        r = c.post("/api/replay", json={"recordings": ["../../etc/passwd"]})
        assert r.status_code in (404, 422)
        r = c.post("/api/replay", json={"recordings": lab.names + lab.names[:1]})
        assert r.status_code == 422 and "recordings" in r.json()["message"]
        c.delete("/api/replay")
        r = c.patch("/api/replay", json={"t": 1.0})
        assert r.status_code == 409 and "no replay" in r.json()["message"]
        c.post("/api/replay", json={"recordings": lab.names[:1]})
        for body, field in (({"speed": 20}, "speed"), ({"t": 9.0}, "t"), ({"t": -1}, "t")):
            r = c.patch("/api/replay", json=body)
            assert r.status_code == 422 and field in r.json()["message"], body
            assert "allowed" in r.json()["message"]


def test_replay_is_refused_during_a_trial_and_a_trial_ends_a_replay(lab):
    with lab.client() as c:
        c.post("/api/replay", json={"recordings": lab.names})
        trial = c.post("/api/trials", json={"duration_s": 3, "record": False}).json()
        assert c.get("/api/replay").json() == {"active": False}
        scene = scene_after_frame(c)
        assert "running" in scene["status"] and not scene["ghost"]["visible"]
        r = c.post("/api/replay", json={"recordings": lab.names[:1]})
        assert r.status_code == 409 and r.json()["trial_id"] == trial["id"]
        c.post(f"/api/trials/{trial['id']}/stop")
        wait_status(c, trial["id"])
        assert c.post("/api/replay", json={"recordings": lab.names[:1]}).status_code == 200
        c.delete("/api/replay")


def test_without_the_scene_replay_says_so(tmp_path):
    server = start_server(tmp_path, "--no-scene")
    try:
        with server.client() as c:
            r = c.get("/api/replay")
            assert r.status_code == 409 and "--no-scene" in r.json()["message"]
            assert c.get("/api/scene").json() == {"enabled": False}
    finally:
        stop_server(server)
