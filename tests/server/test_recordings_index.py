"""The recordings listing through the index on a real `vgc serve`: filters, sorting,
notes and tags set with PATCH, kept through a restart and a deleted index; a foreign
page may not annotate."""

from __future__ import annotations

import os

from vgc_core.recording.index import INDEX_NAME

from .conftest import start_server, stop_server, wait_status


def _trial(c, controller: str, path: str = "step") -> dict:
    t = c.post("/api/trials", json={"path": {"kind": path}, "controller": controller,
                                   "duration_s": 0.2}).json()  # fmt: skip
    return wait_status(c, t["id"])


def test_notes_and_tags_filter_the_listing_and_survive_a_restart_and_a_lost_index(tmp_path):
    s = start_server(tmp_path)
    try:
        with s.client() as c:
            pid, vg = _trial(c, "pid"), _trial(c, "vg", "circle")
            r = c.patch(
                f"/api/recordings/{pid['recording']}",
                json={"notes": "first of the day", "tags": ["baseline", "day 1"]},
            )
            assert r.status_code == 200, r.text
            assert r.json()["tags"] == ["baseline", "day 1"]
            c.patch(f"/api/recordings/{vg['recording']}", json={"tags": ["day 1"]})
            names = lambda **q: [x["name"] for x in c.get("/api/recordings", params=q).json()]  # noqa: E731
            assert set(names(tag="day 1")) == {pid["recording"], vg["recording"]}
            assert names(tag="baseline") == [pid["recording"]]
            assert names(controller="vg") == [vg["recording"]]
            assert names(q="FIRST OF") == [pid["recording"]]
            assert names(sort="name", order="asc") == sorted([pid["recording"], vg["recording"]])
            in_use = c.get("/api/recordings/tags").json()
            assert in_use == [{"tag": "day 1", "count": 2}, {"tag": "baseline", "count": 1}]
            bad = c.patch(f"/api/recordings/{pid['recording']}", json={"tags": ["no;way"]})
            assert bad.status_code == 422 and "tags" in bad.json()["message"]
            assert c.patch("/api/recordings/none.mcap", json={"notes": "x"}).status_code == 404
            assert c.get("/api/recordings", params={"sort": "evil"}).status_code == 422
            foreign = c.patch(f"/api/recordings/{pid['recording']}", json={"notes": "owned"},
                              headers={"Origin": "http://evil.example"})  # fmt: skip
            assert foreign.status_code == 403
    finally:
        stop_server(s)
    for suffix in ("", "-wal", "-shm"):  # the index lost with the server down
        if os.path.exists(str(s.recordings / INDEX_NAME) + suffix):
            os.unlink(str(s.recordings / INDEX_NAME) + suffix)
    s = start_server(tmp_path)
    try:
        with s.client() as c:
            row = next(x for x in c.get("/api/recordings").json() if x["name"] == pid["recording"])
            assert row["notes"] == "first of the day" and row["tags"] == ["baseline", "day 1"]
            assert (s.recordings / INDEX_NAME).is_file()
            assert c.delete(f"/api/recordings/{pid['recording']}").status_code == 204
            assert not (s.recordings / "notes" / f"{pid['recording']}.json").exists()
            assert [x["name"] for x in c.get("/api/recordings").json()] == [vg["recording"]]
    finally:
        stop_server(s)
