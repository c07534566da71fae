"""Loads that once delayed the emergency stop, and a bare emergency-stop client.

Shared by tests/server/test_estop.py (threads in the test process) and
bench/bench_estop.py (each load in a process of its own, so that the measuring client
never waits for the load's interpreter lock). Run one load from the command line:

    python -m tests.server.loads URL KIND SECONDS
"""

from __future__ import annotations

import json
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from urllib.parse import urlsplit

import httpx

__all__ = ["LOAD_KINDS", "EstopTimeout", "load_functions", "applied", "estop_raw"]

LOAD_KINDS = (
    "huge JSON bodies", "near-limit JSON plans", "text uploads", "workspace maps",
    "slow-loris uploads", "robot-state polling",
)  # fmt: skip


def load_functions(url: str) -> dict[str, tuple[int, Callable[[], object]]]:
    """Per load kind: (how many clients, what one client does in a loop)."""
    port = urlsplit(url).port
    huge = b'{"path": {"kind": "waypoints", "points_m": [' + b"[0.0, 0.0, 0.8], " * 2_400_000
    near = {"path": {"kind": "waypoints",
                     "points_m": [[0.01 * (i % 7), 0.0, 0.8] for i in range(19_000)]}}  # fmt: skip
    csv = "x,y,z\n" + "0.01,0.0,0.8\n" * 110_000

    def post(path: str, **kw: object) -> Callable[[], object]:
        return lambda: httpx.post(url + path, timeout=60, **kw)

    def slow_loris() -> None:
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            s.sendall(f"POST /api/plan HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: "
                      "application/json\r\nContent-Length: 1000000\r\n\r\n".encode())  # fmt: skip
            for _ in range(20):
                s.sendall(b" ")
                time.sleep(0.1)

    def workspace() -> object:
        return httpx.get(url + "/api/workspace?points=21&plane=all", timeout=120)

    return {
        "huge JSON bodies": (3, post("/api/plan", content=huge,
                                     headers={"content-type": "application/json"})),
        "near-limit JSON plans": (3, post("/api/plan", json=near)),
        "text uploads": (8, post("/api/waypoints/parse", content=csv,
                                 headers={"content-type": "text/plain"})),
        "workspace maps": (3, workspace),
        "slow-loris uploads": (20, slow_loris),
        "robot-state polling": (20, lambda: httpx.get(url + "/api/robot", timeout=30)),
    }  # fmt: skip


def _loop(stop: threading.Event, fn: Callable[[], object]) -> None:
    while not stop.is_set():
        try:
            fn()
        except (httpx.HTTPError, OSError):
            time.sleep(0.01)


@contextmanager
def applied(url: str, kind: str, settle_s: float = 1.0) -> Iterator[None]:
    """Run load ``kind`` against ``url`` in threads while the block runs."""
    workers, fn = load_functions(url)[kind]
    stop = threading.Event()
    threads = [threading.Thread(target=_loop, args=(stop, fn), daemon=True)
               for _ in range(workers)]  # fmt: skip
    for t in threads:
        t.start()
    try:
        time.sleep(settle_s)  # let it build up
        yield
    finally:
        stop.set()
        for t in threads:
            t.join(60)


class EstopTimeout(TimeoutError):
    """An emergency stop that got no answer: in which phase it waited, and from which
    local port (to find its connection in ``ss``)."""

    def __init__(self, phase: str, local_port: int | None, timeout_s: float) -> None:
        super().__init__(f"no {phase} in {timeout_s:g} s (local port {local_port})")
        self.phase = phase
        self.local_port = local_port


def estop_raw(port: int, timeout_s: float = 30.0) -> tuple[int, dict, int]:
    """Press the emergency stop as a bare client would, on a new connection: (when the
    connection was started, the answer, when the answer was complete), monotonic ns.
    A raw socket keeps the client library's own costs out of the measurement. No answer
    within ``timeout_s`` raises EstopTimeout, which says whether the connection was
    never accepted ("connect"), or accepted and not answered ("answer")."""
    sent = time.monotonic_ns()
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=timeout_s)
    except TimeoutError:
        raise EstopTimeout("connect", None, timeout_s) from None
    with s:
        local_port = s.getsockname()[1]
        try:
            s.sendall(f"POST /api/estop HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                      "Content-Length: 0\r\nConnection: close\r\n\r\n".encode())  # fmt: skip
            data = b""
            while chunk := s.recv(65536):
                data += chunk
        except TimeoutError:
            raise EstopTimeout("answer", local_port, timeout_s) from None
    answered = time.monotonic_ns()
    head, _, body = data.partition(b"\r\n\r\n")
    if not head.startswith(b"HTTP/1.1 200"):
        raise AssertionError(f"the emergency stop answered {head[:80]!r}")
    return sent, json.loads(body), answered


if __name__ == "__main__":
    target, kind, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    with applied(target, kind, settle_s=seconds):
        pass
