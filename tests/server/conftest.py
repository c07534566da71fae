"""A real `vgc serve` on a random loopback port: a fresh one (and folder) per test
(``server``), or one per module for modules whose tests leave it idle
(``module_server``)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from tests.waiting import wait_until


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Server:
    url: str
    port: int
    recordings: Path
    proc: subprocess.Popen
    log_path: Path
    token: str | None = None
    _shared: httpx.Client | None = field(default=None, repr=False)

    def log_tail(self, lines: int = 60) -> str:
        """The server's last output lines (its tracebacks), for failure messages."""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=30)

    @property
    def api(self) -> httpx.Client:
        """One client kept for the server's life (closed by ``stop_server``), for tests
        that make one-off calls: a fresh ``client()`` per call leaves its socket open."""
        if self._shared is None:
            self._shared = self.client()
        return self._shared


def start_server(tmp_path: Path, *extra: str, env: dict[str, str] | None = None) -> Server:
    """``vgc serve`` with ``extra`` options (and ``env`` added to the environment)."""
    port = free_port()
    recordings = tmp_path / "recordings"
    log = open(tmp_path / f"serve-{port}.log", "w")  # noqa: SIM115 - read by the error path
    proc = subprocess.Popen(
        [sys.executable, "-m", "vgc_cli", "serve", "--port", str(port), "--recordings",
         str(recordings), *extra],
        stdout=log, stderr=subprocess.STDOUT, text=True,
        env=None if env is None else {**os.environ, **env},
    )  # fmt: skip
    log.close()  # the server writes through its own descriptor; this one is not needed
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"vgc serve exited: {Path(log.name).read_text()}")
        try:
            if httpx.get(url + "/api/health", timeout=1).status_code == 200:
                return Server(url, port, recordings, proc, Path(log.name))
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError("vgc serve did not become healthy in 60 s")


def children_named(parent: int, name: str) -> list[int]:
    """The pids of ``parent``'s children whose name (/proc/PID/comm) is ``name``: the
    robot process calls itself vgc-robot, the workers vgc-work."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/comm") as f:
                comm = f.read().strip()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and comm == name:
            out.append(int(entry))
    return out


def stop_server(server: Server) -> None:
    if server._shared is not None:
        server._shared.close()
    server.proc.terminate()
    try:
        server.proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        server.proc.kill()


@pytest.fixture
def server(tmp_path) -> Iterator[Server]:
    s = start_server(tmp_path)
    yield s
    stop_server(s)


@pytest.fixture(scope="session")
def module_server(tmp_path_factory) -> Iterator[Server]:
    """One `vgc serve` shared by the tests of every module that opts in (a server costs
    3-5 s to start on this machine; ten modules share this one). Each test must leave
    it as it found it: idle, no viewer, no experiment running, and assert nothing about
    what other tests left (counts of trials or recordings). A module opts in by
    overriding ``server``::

        @pytest.fixture
        def server(module_server):
            yield module_server
            settle(module_server)
    """
    s = start_server(tmp_path_factory.mktemp("shared"))
    yield s
    stop_server(s)


@pytest.fixture(scope="module")
def fresh_module_server(tmp_path_factory) -> Iterator[Server]:
    """A `vgc serve` of the module's own, for tests that look at a server no trial has
    run on yet (the scene at rest)."""
    s = start_server(tmp_path_factory.mktemp("fresh"))
    yield s
    stop_server(s)


def settle(server: Server) -> None:
    """Leave a shared server as the next test expects it: no trial running. A test that
    left one running is stopped here, so one failure cannot cascade into the next."""
    with server.client() as c:
        current = c.get("/api/robot").json()["trial_id"]
        if current is not None:
            c.post(f"/api/trials/{current}/stop")
            wait_status(c, current)


def wait_status(client: httpx.Client, trial_id: str, done=("completed", "stopped", "aborted"),
                timeout: float = 60.0) -> dict:  # fmt: skip
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        trial = client.get(f"/api/trials/{trial_id}").json()
        if trial["status"] in done:
            return trial
        time.sleep(0.05)
    raise AssertionError(f"trial {trial_id} did not reach {done} in {timeout} s")


def wait_trial_time(client: httpx.Client, trial_id: str, seconds: float,
                    timeout: float = 60.0) -> dict:  # fmt: skip
    """Wait until the running trial has done ``seconds`` of its steps (its own clock,
    not the wall's: a busy machine slows the wall, never the count), and return it."""

    def far_enough() -> dict | None:
        trial = client.get(f"/api/trials/{trial_id}").json()
        if trial["status"] in ("completed", "stopped", "aborted"):
            raise AssertionError(f"trial {trial_id} ended ({trial['status']}) before {seconds} s")
        done_s = trial["progress"] * trial["spec"]["duration_s"]
        return trial if trial["status"] != "planning" and done_s >= seconds else None

    return wait_until(far_enough, timeout, f"trial {trial_id} reaching {seconds} s of its steps")


@pytest.fixture(scope="session", autouse=True)
def _compiled_before_any_server(compiled_kernels) -> None:
    """Every test here starts a `vgc serve`, whose robot process must be healthy within
    60 s: fill the compile cache first (tests/conftest.py), whatever ran before."""
