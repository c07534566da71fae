"""No page on another origin, and no host name but ours, can drive the robot; bodies are
bounded; the token is checked before a body is read; errors never echo the input back.

Each test is an attack against a real `vgc serve` on loopback (docs/safety.md lists
them beside the hazards they prove mitigated). One server per module where the attack
leaves it intact.
"""

from __future__ import annotations

import json
import re
import socket
import time

import httpx
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from .conftest import start_server, stop_server, wait_status

EVIL = "rebind.evil.example"
TOKEN = "lab-token-123"


@pytest.fixture(scope="module")
def open_server(tmp_path_factory):
    """No token; one extra allowed name; a short body deadline (for the slow-body test)."""
    s = start_server(tmp_path_factory.mktemp("access"), "--allowed-host", "robot-pc.lab",
                     "--body-timeout", "1.5")  # fmt: skip
    yield s
    stop_server(s)


@pytest.fixture(scope="module")
def token_server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("access-token")
    token_file = folder / "token"
    token_file.write_text(TOKEN + "\n")
    token_file.chmod(0o600)
    s = start_server(folder, "--token-file", str(token_file))
    yield s
    stop_server(s)


LIMIT = 2_000_000
"""The server's default body limit, bytes (server/security.py AccessPolicy)."""


def _rebinding(port: int) -> dict[str, str]:
    """The headers a browser sends from a page on a rebound name (DNS rebinding)."""
    return {"Host": f"{EVIL}:{port}", "Origin": f"http://{EVIL}:{port}"}


def _raw(port: int, request: bytes, read_s: float = 5.0) -> bytes:
    """Send raw bytes, return what came back within read_s (the test controls every
    header, and may stop sending before the body)."""
    with socket.create_connection(("127.0.0.1", port), timeout=read_s) as s:
        s.sendall(request)
        chunks = []
        deadline = time.monotonic() + read_s
        while time.monotonic() < deadline:
            try:
                data = s.recv(65536)
            except TimeoutError:
                break
            if not data:
                break
            chunks.append(data)
            if b"\r\n\r\n" in b"".join(chunks):
                head, _, rest = b"".join(chunks).partition(b"\r\n\r\n")
                length = [
                    ln for ln in head.split(b"\r\n") if ln.lower().startswith(b"content-length")
                ]
                if length and len(rest) >= int(length[0].split(b":")[1]):
                    break
        return b"".join(chunks)


def test_a_rebound_host_cannot_start_stop_or_delete(open_server):
    port = open_server.port
    with open_server.client() as c:
        r = c.post("/api/trials", json={"path": {"kind": "circle"}}, headers=_rebinding(port))
        assert r.status_code == 403 and r.json()["error"] == "host_not_allowed"
        assert EVIL in r.json()["message"] and "--allowed-host" in r.json()["message"]
        assert c.get("/api/trials").json() == []  # nothing was started
        # A recording to try to delete, made by a legitimate client.
        trial = c.post("/api/trials", json={"path": {"kind": "step"}, "duration_s": 0.2}).json()
        done = wait_status(c, trial["id"])
        name = done["recording"]
        r = c.delete(f"/api/recordings/{name}", headers=_rebinding(port))
        assert r.status_code == 403
        r = c.post(f"/api/trials/{trial['id']}/stop", headers=_rebinding(port))
        assert r.status_code == 403
        # Reads too: a rebound page must not read the lab's data either.
        assert c.get("/api/recordings", headers=_rebinding(port)).status_code == 403
        assert (
            c.get(f"/api/recordings/{name}/download", headers=_rebinding(port)).status_code == 403
        )
        assert name in [r["name"] for r in c.get("/api/recordings").json()]


def _ws(port: int, path: str, origin: str, host: str | None = None):
    """A WebSocket handshake to 127.0.0.1:port whose Host is ``host`` (what a browser on
    a rebound name sends) and whose Origin is ``origin``."""
    sub = ["viser-v1.1.1"] if path == "/viser" else None
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    uri = f"ws://{host or f'127.0.0.1:{port}'}{path}"
    return connect(uri, sock=sock, origin=origin, subprotocols=sub, open_timeout=10)


@pytest.mark.parametrize("path", ["/api/telemetry", "/viser"])
def test_a_rebound_host_or_foreign_origin_cannot_open_the_sockets(open_server, path):
    port = open_server.port
    for host, origin in [
        (f"{EVIL}:{port}", f"http://{EVIL}:{port}"),  # DNS rebinding
        (None, "http://evil.example"),  # another site in the visitor's browser
        (None, f"http://localhost:{port + 1}"),  # another local page (another port)
        (None, f"https://127.0.0.1:{port}"),  # another scheme
        (None, "null"),  # a sandboxed frame or a file: page
    ]:
        with pytest.raises(InvalidStatus) as err:  # noqa: SIM117 - the raise is the handshake's
            with _ws(port, path, origin, host) as ws:
                ws.recv(timeout=5)
        assert err.value.response.status_code == 403, (host, origin)
    # The server's own page still connects, by either loopback name.
    for origin in (f"http://127.0.0.1:{port}", f"http://localhost:{port}"):
        with _ws(port, path, origin) as ws:
            if path == "/api/telemetry":
                assert json.loads(ws.recv(timeout=10))["type"] == "status"


def test_a_foreign_origin_cannot_change_anything_over_http(open_server):
    port = open_server.port
    with open_server.client() as c:
        for origin in ("http://evil.example", f"http://localhost:{port + 1}", "null-ish"):
            r = c.post("/api/trials", json={"path": {"kind": "step"}}, headers={"Origin": origin})
            assert r.status_code == 403 and r.json()["error"] == "origin_not_allowed", origin
        # A "simple" cross-site form post (no preflight in a browser) is refused too.
        headers = {"Origin": "http://evil.example", "Content-Type": "text/plain"}
        r = c.post("/api/waypoints/parse", content="x,y,z\n0,0,0.8\n", headers=headers)
        assert r.status_code == 403
        # Our own page may.
        r = c.post("/api/plan", json={"path": {"kind": "step"}},
                   headers={"Origin": f"http://localhost:{port}"})  # fmt: skip
        assert r.status_code == 200
        # And the emergency stop is open to anyone who can reach the port, by design.
        r = c.post("/api/estop", headers=_rebinding(port))
        assert r.status_code == 200 and r.json()["outputs_zeroed"] is True


def test_an_allowed_host_name_is_accepted(open_server):
    port = open_server.port
    with open_server.client() as c:
        h = {"Host": f"robot-pc.lab:{port}", "Origin": f"http://robot-pc.lab:{port}"}
        assert c.post("/api/plan", json={"path": {"kind": "step"}}, headers=h).status_code == 200
        # A page under a configured name may sit behind a TLS proxy (another scheme/port).
        h = {"Host": f"robot-pc.lab:{port}", "Origin": "https://robot-pc.lab"}
        assert c.post("/api/plan", json={"path": {"kind": "step"}}, headers=h).status_code == 200
        assert c.get("/api/health", headers={"Host": f"other.lab:{port}"}).status_code == 403


def test_every_answer_carries_the_security_headers(open_server):
    with open_server.client() as c:
        for path in ("/", "/app.js", "/api/health", "/docs", "/viser/", "/api/nothing-here"):
            r = c.get(path)
            csp = r.headers.get("content-security-policy", "")
            assert "frame-ancestors 'self'" in csp, path
            assert r.headers.get("x-content-type-options") == "nosniff", path
            assert r.headers.get("referrer-policy") == "no-referrer", path
        dash = c.get("/").headers["content-security-policy"]
        assert "script-src 'self'" in dash and "unsafe-inline" not in dash


def test_docs_work_offline(open_server):
    with open_server.client() as c:
        page = c.get("/docs")
        assert page.status_code == 200 and "swagger" in page.text.lower()
        assert "cdn." not in page.text and "https://" not in page.text
        # Every script and stylesheet it names is served by this server.
        import re

        assets = re.findall(r'(?:src|href)="(/[^"]+)"', page.text)
        assert any(a.endswith(".js") for a in assets) and any(a.endswith(".css") for a in assets)
        for asset in assets:
            assert c.get(asset).status_code == 200, asset
        assert c.get("/openapi.json").status_code == 200


def test_the_token_is_checked_before_the_body_is_read(token_server):
    port = token_server.port
    # Headers announcing 50 MB, then nothing: the answer must come without the body.
    head = (f"POST /api/plan HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: "
            f"application/json\r\nContent-Length: 50000000\r\n\r\n").encode()  # fmt: skip
    t0 = time.monotonic()
    answer = _raw(port, head)
    assert answer.startswith(b"HTTP/1.1 401"), answer[:200]
    assert time.monotonic() - t0 < 3.0
    with token_server.client(TOKEN) as c:
        assert c.post("/api/plan", json={"path": {"kind": "step"}}).status_code == 200
    with token_server.client() as c:  # reads need no token; the e-stop needs none
        assert c.get("/api/recordings").status_code == 200
        assert c.post("/api/estop").status_code == 200
        r = c.post("/api/trials", json={})
        assert r.status_code == 401 and "Bearer" in r.json()["message"]


def test_the_token_file_keeps_the_token_off_the_command_line(token_server):
    with open(f"/proc/{token_server.proc.pid}/cmdline", "rb") as f:
        cmdline = f.read()
    assert TOKEN.encode() not in cmdline


def test_a_body_over_the_limit_is_refused_before_it_is_read(open_server):
    port = open_server.port
    head = (f"POST /api/plan HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: "
            f"application/json\r\nContent-Length: 70000000\r\n\r\n").encode()  # fmt: skip
    answer = _raw(port, head)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"at most" in answer
    # One byte over the limit, announced and never sent: refused at once on the length
    # alone (reading first would wait out the 1.5 s body deadline: a 408).
    over = head.replace(b"70000000", str(LIMIT + 1).encode())
    answer = _raw(port, over)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    # Chunked, no length announced: refused once the limit is passed (2.5 MB, between
    # the limit and twice it).
    with open_server.client() as c:

        def chunks():
            for _ in range(250):
                yield b"[" * 10_000

        r = c.post("/api/plan", content=chunks(), headers={"Content-Type": "application/json"})
        assert r.status_code == 413 and r.json()["error"] == "body_too_large"


def test_a_slow_body_times_out(open_server):
    port = open_server.port
    head = (f"POST /api/plan HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: "
            f"application/json\r\nContent-Length: 1000\r\n\r\n{{").encode()  # fmt: skip
    t0 = time.monotonic()
    answer = _raw(port, head, read_s=10)
    assert answer.startswith(b"HTTP/1.1 408"), answer[:200]
    assert 1.0 < time.monotonic() - t0 < 6.0


def test_errors_never_echo_more_than_an_excerpt_nor_name_the_folders(open_server):
    with open_server.client() as c:
        points = [[0.0, 0.0, 0.8]] * 30_000 + [[1e9, "x", 0.0]]
        r = c.post("/api/plan", json={"path": {"kind": "waypoints", "points_m": points}})
        assert r.status_code in (413, 422)
        assert len(r.content) < 2000, len(r.content)
        too_many = [[0.0, 0.0, 0.8 + 1e-6 * i] for i in range(25_000)]
        r = c.post("/api/plan", json={"path": {"kind": "waypoints", "points_m": too_many}})
        assert r.status_code == 422 and len(r.content) < 2000
        assert "20,000" in r.json()["message"] or "20000" in r.json()["message"]
        bad = c.get("/api/recordings/..%2F..%2Fetc%2Fpasswd.mcap")
        body = bad.text + c.get("/api/recordings/nope.mcap").text
        assert str(open_server.recordings) not in body
        assert str(open_server.recordings.parent) not in body


def test_a_broken_content_length_is_a_clean_400(open_server):
    port = open_server.port
    head = (f"POST /api/plan HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: "
            f"banana\r\n\r\n").encode()  # fmt: skip
    answer = _raw(port, head)
    assert answer.startswith(b"HTTP/1.1 400"), answer[:200]


def test_host_header_variants(open_server):
    port = open_server.port
    for host, ok in [(f"127.0.0.1:{port}", True), (f"localhost:{port}", True),
                     (f"LOCALHOST:{port}", True), (f"[::1]:{port}", True),
                     (f"127.0.0.2:{port}", True), (f"{EVIL}", False),
                     (f"localhost.{EVIL}:{port}", False), ("", False),
                     (f"127.0.0.1.nip.io:{port}", False)]:  # fmt: skip
        r = httpx.get(f"http://127.0.0.1:{port}/api/health", headers={"Host": host}, timeout=10)
        assert (r.status_code == 200) == ok, (host, r.status_code)


def _changing_routes(client) -> list[tuple[str, str]]:
    """Every route that changes something (all but reads), from the server's own OpenAPI:
    a route added later is covered without editing this test."""
    spec = client.get("/openapi.json").json()
    out = []
    for path, ops in spec["paths"].items():
        for method in ops:
            if method in ("post", "put", "patch", "delete") and path != "/api/estop":
                out.append((method.upper(), re.sub(r"\{[^}]+\}", "x", path)))
    return out


def test_no_changing_route_answers_a_foreign_origin_or_a_missing_token(open_server, token_server):
    with open_server.client() as c:
        routes = _changing_routes(c)
        assert {("POST", "/api/experiments"), ("POST", "/api/tune"),
                ("PATCH", "/api/recordings/x")} <= set(routes)  # fmt: skip
        for method, path in routes:
            r = c.request(method, path, json={}, headers={"Origin": "http://evil.example"})
            assert r.status_code == 403, (method, path, r.status_code)
    with token_server.client() as c:
        for method, path in routes:
            r = c.request(method, path, json={})
            assert r.status_code == 401, (method, path, r.status_code)
