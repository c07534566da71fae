"""The telemetry WebSocket: status, decimated samples, origin check."""

from __future__ import annotations

import json
import socket
import time

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from tests.server.conftest import settle, wait_status
from tests.waiting import wait_until


@pytest.fixture
def server(module_server):
    """The module's tests share one server; each leaves it idle with no viewer left."""
    yield module_server
    settle(module_server)
    with module_server.client() as c:
        wait_until(lambda: c.get("/api/health").json()["telemetry_viewers"] == 0, 30,
                   "the test's viewers to be gone")  # fmt: skip


def test_viewers_get_status_and_samples_at_their_rate(server):
    ws_url = f"ws://127.0.0.1:{server.port}/api/telemetry"
    with connect(ws_url + "?rate=20") as slow, connect(ws_url + "?rate=100") as fast:
        assert json.loads(slow.recv(timeout=10))["type"] == "status"
        assert json.loads(fast.recv(timeout=10))["type"] == "status"
        with server.client() as c:
            trial = c.post("/api/trials", json={"duration_s": 1.0}).json()
            samples = {"slow": [], "fast": []}
            statuses = []
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and len(statuses) < 2:
                msg = json.loads(slow.recv(timeout=10))
                if msg["type"] == "sample":
                    samples["slow"].append(msg)
                else:
                    statuses.append(msg["trial"]["status"])
            wait_status(c, trial["id"])
        for _ in range(200):
            try:
                msg = json.loads(fast.recv(timeout=2))
            except TimeoutError:
                break
            if msg["type"] == "sample":
                samples["fast"].append(msg)
    assert statuses[0] == "running" and statuses[-1] == "completed"
    slow_t = [m["t"] for m in samples["slow"]]
    fast_t = [m["t"] for m in samples["fast"]]
    assert 15 <= len(slow_t) <= 22  # 20 Hz over 1 s
    assert len(fast_t) >= 80  # 100 Hz over 1 s
    assert min(b - a for a, b in zip(slow_t, slow_t[1:], strict=False)) >= 0.049
    m = samples["slow"][-1]
    assert {"x_desired", "x_actual", "lambda_norm", "kp", "kd", "S", "error_m"} <= set(m)


def test_foreign_origins_are_refused(server):
    url = f"ws://127.0.0.1:{server.port}/api/telemetry"
    with pytest.raises(InvalidStatus), connect(url, origin="http://evil.example") as ws:
        ws.recv(timeout=5)
    with connect(url, origin=f"http://127.0.0.1:{server.port}") as ok:
        assert json.loads(ok.recv(timeout=10))["type"] == "status"


def _stuck_viewer(port: int):
    """A viewer that connects and then never reads: a tiny receive buffer, at most one
    message taken off the socket, no pings of its own (so only the server can end it)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    sock.connect(("127.0.0.1", port))
    return connect(f"ws://127.0.0.1:{port}/api/telemetry?rate=100", sock=sock, max_queue=1,
                   ping_interval=None)  # fmt: skip


def test_a_viewer_that_stops_reading_is_dropped_and_the_loop_and_others_carry_on(server):
    with server.client() as c, _stuck_viewer(server.port) as stuck:
        with connect(f"ws://127.0.0.1:{server.port}/api/telemetry?rate=10") as healthy:
            assert c.get("/api/health").json()["telemetry_viewers"] == 2
            trial = c.post("/api/trials", json={"duration_s": 60, "record": False}).json()
            got, t0 = [], time.monotonic()
            while c.get("/api/health").json()["telemetry_viewers"] == 2:
                assert time.monotonic() - t0 < 30, "the stuck viewer was never dropped"
                while True:  # the healthy viewer keeps draining its messages
                    try:
                        msg = json.loads(healthy.recv(timeout=0.05))
                    except TimeoutError:
                        break
                    if msg["type"] == "sample":
                        got.append(msg["t"])
            dropped_after = time.monotonic() - t0
            running = c.get(f"/api/trials/{trial['id']}").json()
            assert running["status"] == "running"
            assert 5 <= dropped_after <= 15  # two missed keepalive periods (PING_S = 5 s)
            # The loop kept to its schedule while the stuck viewer's buffers filled...
            assert running["progress"] * 60 == pytest.approx(dropped_after, abs=2.0)
            # ...and the healthy viewer got its 10 Hz throughout.
            assert len(got) >= 0.8 * 10 * (got[-1] - got[0]) and got[-1] - got[0] > 4
            c.post(f"/api/trials/{trial['id']}/stop")
            wait_status(c, trial["id"])
        del stuck
