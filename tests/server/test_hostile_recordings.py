"""A real `vgc serve` whose recordings folder is hostile (tests/recording/hostile.py).

One server for the module. The listing answers 200 with each bad entry flagged; every
endpoint that reads a recording answers 4xx (never 5xx) for a bad one; no body names
the server's folders; a link out of the folder is not followed; the running trial's
recording is not downloadable; a download raced against deletion, a rename over the
file or a file still growing is complete and correct, or a clean error.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.recording import hostile
from tests.recording.conftest import record
from tests.server.conftest import start_server, stop_server, wait_status

READERS = ("detail", "series", "compare_ab", "compare_ba", "csv", "png", "replay")


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    base = tmp_path_factory.mktemp("hostile-server")
    server = start_server(base)
    seeds = base / "seeds"
    seed = Path(record(seeds / "a", "vg", 1.0).recording)
    outside = Path(record(seeds / "b", "pid", 0.5).recording)
    server.planted = hostile.plant(server.recordings, seed, outside, thorough=False)
    server.outside = outside
    server.secrets = {str(base), str(base.resolve()), str(server.recordings.resolve())}
    yield server
    hostile.restore_permissions(server.recordings)
    stop_server(server)


def _clean(server, r: httpx.Response) -> None:
    """Never a 5xx; error bodies are sentences; no body names the server's folders."""
    assert r.status_code < 500, (r.request.url, r.status_code, r.text, server.log_tail())
    if r.status_code >= 400:
        body = r.json()
        assert set(body) >= {"error", "message"} and body["message"], body
        assert "Traceback" not in r.text
    text = r.content.decode("utf-8", "replace") if r.status_code != 200 else ""
    if r.headers.get("content-type", "").startswith(("application/json", "text/")):
        text = r.text
    for secret in server.secrets:
        assert secret not in text, (r.request.url, text[:500])


def test_the_listing_answers_200_with_each_bad_entry_flagged(lab):
    with lab.client() as c:
        r = c.get("/api/recordings")
        _clean(lab, r)
        assert r.status_code == 200, r.text
        rows = r.json()
    names = [row["name"] for row in rows]
    assert len(names) == len(set(names))
    expected = {p.name: p for p in lab.planted if p.expect != "absent"}
    assert set(expected) <= set(names)
    for name in set(names) - set(expected):  # the seed trial the server made, if any
        assert rows[names.index(name)]["status"] == "completed"
    for row in rows:
        p = expected.get(row["name"])
        if p is None or p.expect == "ok":
            continue
        wanted = hostile.BAD_STATES if p.expect == "flagged" else (p.expect,)
        assert row["status"] in wanted and row["problem"], (p, row)


def _requests(c: httpx.Client, name: str, expect: str) -> dict[str, httpx.Response]:
    out = {
        "detail": c.get(f"/api/recordings/{name}"),
        "series": c.get(f"/api/recordings/{name}/series", params={"points": 100}),
        "compare_ab": c.get("/api/compare", params={"a": "good.mcap", "b": name}),
        "compare_ba": c.get("/api/compare", params={"a": name, "b": "good.mcap"}),
        "csv": c.get("/api/compare.csv", params={"a": "good.mcap", "b": name}),
        "replay": c.post("/api/replay", json={"recordings": [name]}),
        "download": c.get(f"/api/recordings/{name}/download"),
    }
    if out["replay"].status_code == 200:
        c.delete("/api/replay")
    if expect in ("ok", "unreadable"):  # drawing takes a while: not for every damaged copy
        out["png"] = c.get("/api/compare.png", params={"a": name, "b": "good.mcap"})
    return out


def test_every_endpoint_answers_4xx_never_5xx_for_each_bad_entry(lab):
    unreadable = {p.name for p in lab.planted if p.expect == "unreadable"}
    with lab.client() as c:
        for p in lab.planted:
            if p.expect == "absent":
                continue
            answers = _requests(c, p.name, p.expect)
            for what, r in answers.items():
                _clean(lab, r)
                if p.name in unreadable and what in READERS:
                    assert 400 <= r.status_code < 500, (p, what, r.text)
                if r.status_code in (404, 422):
                    assert p.name in r.json()["message"] or "\\" in p.name, (p, what, r.text)
            if p.expect == "ok":
                for what in READERS:
                    assert answers[what].status_code == 200, (p, what, answers[what].text)
            download = answers["download"]
            if download.status_code == 200:
                assert download.content == (lab.recordings / p.name).read_bytes(), p
                assert f'filename="{p.name}"' in download.headers["content-disposition"]


def test_a_link_out_of_the_folder_is_not_followed(lab):
    """The link's target (a recording outside the folder) is never opened nor stat'ed:
    its size and its start time appear nowhere."""
    target = lab.outside.read_bytes()
    with lab.client() as c:
        listing = c.get("/api/recordings")
        detail = c.get("/api/recordings/link_outside.mcap")
        series = c.get("/api/recordings/link_outside.mcap/series")
        download = c.get("/api/recordings/link_outside.mcap/download")
    row = next(r for r in listing.json() if r["name"] == "link_outside.mcap")
    assert row["status"] == "unreadable" and "link" in row["problem"]
    assert row["size_bytes"] == 0 and row["start_time"] == "" and row["duration_s"] is None
    stamp = _start_time(lab.outside)
    assert stamp not in listing.text and f'"size_bytes":{len(target)}' not in listing.text
    for r in (detail, series, download):
        _clean(lab, r)
        assert r.status_code == 404 and "link" in r.json()["message"], r.text
        assert stamp not in r.text and target[:8] not in r.content


def _start_time(path: Path) -> str:
    """The recording's start time, read with mcap directly."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        meta = next(m for m in make_reader(f).iter_metadata() if m.name == "trial")
    return meta.metadata["start_time"]


def test_the_running_trials_recording_cannot_be_downloaded(lab):
    with lab.client() as c:
        trial = c.post("/api/trials", json={"duration_s": 20}).json()
        try:
            name = trial["recording"]
            r = c.get(f"/api/recordings/{name}/download")
            _clean(lab, r)
            assert r.status_code == 409, (r.status_code, r.headers)
            assert r.json()["trial_id"] == trial["id"], r.text
            assert name in r.json()["message"]
        finally:
            c.post(f"/api/trials/{trial['id']}/stop")
            wait_status(c, trial["id"])
        r = c.get(f"/api/recordings/{name}/download")
        assert r.status_code == 200 and r.content == (lab.recordings / name).read_bytes()


def _meddle(path: Path, mode: str, delay_s: float, other: Path, stop: threading.Event) -> None:
    time.sleep(delay_s)
    if mode == "delete":
        path.unlink(missing_ok=True)
    elif mode == "rename_over":
        os.replace(other, path)
    elif mode == "grow":
        with open(path, "ab") as f:
            while not stop.is_set():
                f.write(os.urandom(256 * 1024))
                f.flush()
                time.sleep(0.001)


def _race_once(c, lab, i: int, mode: str, original: bytes, other_bytes: bytes) -> str:
    name = f"race_{i:02d}.mcap"
    path = lab.recordings / name
    path.write_bytes(original)
    other = lab.recordings / f"race_{i:02d}.next"
    other.write_bytes(other_bytes)
    stop = threading.Event()
    delay = float(np.random.default_rng(i).uniform(0.0, 0.02))
    meddler = threading.Thread(target=_meddle, args=(path, mode, delay, other, stop))
    meddler.start()
    try:
        with c.stream("GET", f"/api/recordings/{name}/download") as r:
            body = b"".join(r.iter_bytes(64 * 1024)) if r.status_code == 200 else r.read()
            time.sleep(0.0005)
    finally:
        stop.set()
        meddler.join()
    if r.status_code != 200:
        _clean(lab, r)
        assert r.status_code == 404, r.text
        return "clean error"
    assert len(body) == int(r.headers["content-length"])
    if mode == "grow":
        assert body == path.read_bytes()[: len(body)] and len(body) >= len(original)
    else:
        assert body in (original, other_bytes), (mode, len(body))
    return "complete"


def test_downloads_raced_against_deletion_are_complete_or_clean_errors(lab):
    """Twenty races on a 16 MB file: deletion, a rename over it, and appends while it is
    served. A broken transfer raises in httpx (RemoteProtocolError) and fails here."""
    rng = np.random.default_rng(5)
    original = rng.integers(0, 256, 16 * 2**20, dtype=np.uint8).tobytes()
    other_bytes = rng.integers(0, 256, 2**20, dtype=np.uint8).tobytes()
    outcomes = []
    with lab.client() as c:
        for i in range(20):
            mode = ("delete", "rename_over", "grow", "delete")[i % 4]
            outcomes.append(_race_once(c, lab, i, mode, original, other_bytes))
    assert "complete" in outcomes
    for leftover in lab.recordings.glob("race_*"):
        leftover.unlink()


def test_reads_survive_a_folder_under_churn(lab):
    """churn.mcap is rewritten in place (cut, regrown, deleted), churn2.mcap replaced
    atomically by a good or a garbage file. Every read answers without a 5xx; a
    download of churn2.mcap is always one whole version of it. (A file cut short in
    place while it is being sent cannot be sent whole: that transfer ends early.)"""
    seed = (lab.recordings / "good.mcap").read_bytes()
    garbage = (lab.recordings / "garbage.mcap").read_bytes()
    stop = threading.Event()

    def churn() -> None:
        i = 0
        while not stop.is_set():
            i += 1
            path = lab.recordings / "churn.mcap"
            path.write_bytes(seed[: (i * 37_000) % len(seed)])
            if i % 3 == 0:
                path.unlink()
            tmp = lab.recordings / "churn.tmp"
            tmp.write_bytes(seed if i % 2 else garbage)
            os.replace(tmp, lab.recordings / "churn2.mcap")

    worker = threading.Thread(target=churn, daemon=True)
    worker.start()
    try:
        with lab.client() as c:
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                _clean(lab, c.get("/api/recordings"))
                for name in ("churn.mcap", "churn2.mcap"):
                    _clean(lab, c.get(f"/api/recordings/{name}"))
                    _clean(lab, c.get(f"/api/recordings/{name}/series"))
                r = c.get("/api/recordings/churn2.mcap/download")
                _clean(lab, r)
                assert r.status_code == 404 or r.content in (seed, garbage)
    finally:
        stop.set()
        worker.join(timeout=30)
    for name in ("churn.mcap", "churn2.mcap"):
        (lab.recordings / name).unlink(missing_ok=True)
