"""Server speed: start-up, control-loop pacing with 0, 1 and 10 telemetry viewers and the
3-D scene running, REST latency under 50 concurrent clients, scene frames reaching a
browser.

Targets (issue 5): starts in < 3 s; loop p99 period error < 0.5 ms at 1 kHz with 10
viewers; scene >= 30 fps in the browser. Run bench/bench_sleep_baseline.py too: the
machine's own pacing noise bounds what any loop here can do.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.bench_sleep_baseline import measure  # noqa: E402
from tests.browser import CHROMIUM, CHROMIUM_ARGS  # noqa: E402
from tests.server.conftest import free_port, start_server, stop_server, wait_status  # noqa: E402


def _viewers(port: int, n: int, stop: threading.Event, counts: list[int]) -> list[threading.Thread]:
    def run(i: int) -> None:
        with connect(f"ws://127.0.0.1:{port}/api/telemetry?rate=30") as ws:
            while not stop.is_set():
                try:
                    ws.recv(timeout=0.5)
                    counts[i] += 1
                except TimeoutError:
                    continue
                except ConnectionClosed:
                    return

    threads = [threading.Thread(target=run, args=(i,), daemon=True) for i in range(n)]
    for t in threads:
        t.start()
    return threads


def pacing(server, viewers: int, seconds: float) -> dict[str, float]:
    stop = threading.Event()
    counts = [0] * viewers
    threads = _viewers(server.port, viewers, stop, counts)
    time.sleep(0.5)
    with server.client() as c:
        trial = c.post("/api/trials", json={"duration_s": seconds, "record": True}).json()
        done = wait_status(c, trial["id"], timeout=seconds + 60)
    stop.set()
    for t in threads:
        t.join(5)
    rate = statistics.mean(counts) / seconds if viewers else 0.0
    return {**done["result"]["pacing_ms"], "viewer_msgs_per_s": rate}


def rest_latency(server, clients: int, seconds: float) -> tuple[float, float, int]:
    lat: list[float] = []
    lock = threading.Lock()
    stop = time.monotonic() + seconds

    def run() -> None:
        with httpx.Client(base_url=server.url, timeout=10) as c:
            while time.monotonic() < stop:
                t0 = time.perf_counter()
                r = c.get("/api/robot")
                dt = time.perf_counter() - t0
                assert r.status_code == 200
                with lock:
                    lat.append(dt)

    threads = [threading.Thread(target=run) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    lat.sort()
    return lat[len(lat) // 2] * 1000, lat[int(len(lat) * 0.99)] * 1000, len(lat)


def browser_fps(server, seconds: float) -> float:
    from playwright.sync_api import sync_playwright

    frames = [0]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})

        def on_ws(ws) -> None:
            ws.on("framereceived", lambda _payload: frames.__setitem__(0, frames[0] + 1))

        page.on("websocket", on_ws)
        page.goto(f"{server.url}/viser/")
        page.wait_for_timeout(4000)
        with server.client() as c:
            c.post("/api/trials", json={"duration_s": seconds + 5, "record": False})
        page.wait_for_timeout(1000)
        start = frames[0]
        page.wait_for_timeout(seconds * 1000)
        got = frames[0] - start
        browser.close()
    return got / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeat", type=int, default=1, help="trials per viewer count")
    parser.add_argument("--priority", choices=("auto", "fifo", "nice", "off"), default="auto",
                        help="the robot process's scheduling (VGC_ROBOT_PRIORITY)")  # fmt: skip
    args = parser.parse_args()
    os.environ["VGC_ROBOT_PRIORITY"] = args.priority
    seconds = 3.0 if args.quick else 10.0
    bare = measure(0.01, int(seconds * 100))
    print(f"machine floor, a bare 10 ms sleep loop in its own process: period error p50 "
          f"{bare['p50']:.3f} ms, p99 {bare['p99']:.3f} ms, max {bare['max']:.3f} ms")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        server = start_server(Path(tmp))
        print(f"vgc serve start-up to healthy: {time.perf_counter() - t0:.2f} s (target < 3 s)")
        with server.client() as c:
            proc = c.get("/api/robot").json()["robot_process"]
        print(f"robot process: pid {proc['pid']}, scheduling {proc['priority']} "
              f"(asked: {args.priority})")  # fmt: skip
        try:
            for n in [v for v in (0, 1, 10) for _ in range(args.repeat)]:
                r = pacing(server, n, seconds)
                print(
                    f"1 kHz trial, {n:2d} telemetry viewers + 3-D scene: block lateness p50 "
                    f"{r['p50']:.3f} ms, p99 {r['p99']:.3f} ms, max {r['max']:.3f} ms"
                    + (f"; each viewer got {r['viewer_msgs_per_s']:.1f} msgs/s" if n else "")
                    + f" (p99 / machine floor: {r['p99'] / max(bare['p99'], 1e-3):.1f}x)"
                )
            p50, p99, count = rest_latency(server, 50, seconds / 2)
            print(
                f"REST GET /api/robot, 50 concurrent clients for {seconds / 2:.0f} s: p50 "
                f"{p50:.1f} ms, p99 {p99:.1f} ms ({count / (seconds / 2):.0f} requests/s)"
            )
            fps = browser_fps(server, seconds / 2)
            print(
                f"3-D scene messages reaching headless chromium during a trial: {fps:.1f}/s "
                f"(target 30: ratio {fps / 30:.2f})"
            )
        finally:
            stop_server(server)
    _ = free_port


if __name__ == "__main__":
    main()
