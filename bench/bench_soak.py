"""Memory over time: a `vgc serve` running back-to-back trials with the 3-D scene and two
telemetry viewers; prints the server's resident memory as it goes.

Usage: bench/bench_soak.py [--minutes 60] [--browser]   (the issue asks for flat memory over
an hour; --browser keeps headless chromium on /viser/ throughout, so the scene really
streams to a client)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.bench_server import _viewers  # noqa: E402
from tests.server.conftest import start_server, stop_server, wait_status  # noqa: E402


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _browser(url: str, stop: threading.Event, frames: list[int]) -> None:
    from playwright.sync_api import sync_playwright

    from tests.browser import CHROMIUM, CHROMIUM_ARGS

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.on(
            "websocket",
            lambda ws: ws.on("framereceived", lambda _: frames.__setitem__(0, frames[0] + 1)),
        )
        page.goto(f"{url}/viser/")
        while not stop.is_set():
            page.wait_for_timeout(1000)
        browser.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--browser", action="store_true", help="a chromium tab on /viser/")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        server = start_server(Path(tmp))
        stop = threading.Event()
        counts = [0, 0]
        _viewers(server.port, 2, stop, counts)
        frames = [0]
        if args.browser:
            threading.Thread(target=_browser, args=(server.url, stop, frames), daemon=True).start()
        samples = []
        end = time.monotonic() + args.minutes * 60
        trials = 0
        try:
            with server.client() as c:
                robot_pid = c.get("/api/robot").json()["robot_process"]["pid"]
                while time.monotonic() < end:
                    t = c.post("/api/trials", json={"duration_s": 20, "record": False}).json()
                    wait_status(c, t["id"], timeout=120)
                    trials += 1
                    samples.append((rss_mb(server.proc.pid), rss_mb(robot_pid)))
                    print(f"after trial {trials}: RSS web {samples[-1][0]:.0f} MB, robot process "
                          f"{samples[-1][1]:.0f} MB, scene frames to the browser {frames[0]}",
                          flush=True)  # fmt: skip
        finally:
            stop.set()
            stop_server(server)
        (web0, robot0), (web1, robot1) = samples[0], samples[-1]
        print(f"{trials} trials in {args.minutes:g} min: RSS web process {web0:.0f} -> "
              f"{web1:.0f} MB ({web1 - web0:+.0f} MB), robot process {robot0:.0f} -> "
              f"{robot1:.0f} MB ({robot1 - robot0:+.0f} MB); scene frames to the browser "
              f"{frames[0]}; telemetry viewers received {counts[0]} and {counts[1]} "
              "messages")  # fmt: skip


if __name__ == "__main__":
    main()
