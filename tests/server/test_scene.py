"""The live 3-D scene: server-side content, and the page drawing in a real browser."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from tests.browser import CHROMIUM, CHROMIUM_ARGS
from tests.server.conftest import settle, wait_status
from tests.waiting import wait_until

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def server(fresh_module_server):
    """The module's tests share a server no other module ran a trial on (the first test
    sees the scene at rest); each leaves it idle."""
    yield fresh_module_server
    settle(fresh_module_server)


ARTIFACTS = ROOT / "test-artifacts"


def test_scene_shows_the_arm_at_rest_then_the_trial_path_and_trail(server):
    with server.client() as c:
        idle = c.get("/api/scene").json()
        assert idle["enabled"] and "idle" in idle["status"]
        nodes = idle["nodes"]
        assert nodes["backbone_segments"] == 7 and nodes["rod_segments"] == 36
        assert nodes["disks"] == 7
        assert idle["tip"] == [0.0, 0.0, 0.87] or np.allclose(idle["tip"], [0, 0, 0.87])
        frames0 = idle["frames_rendered"]
        # The render loop runs at rest (its rate is bench/bench_server.py's business).
        wait_until(lambda: c.get("/api/scene").json()["frames_rendered"] >= frames0 + 10,
                   10, "ten frames of the scene at rest")  # fmt: skip
        trial = c.post("/api/trials", json={"duration_s": 1.5}).json()
        wait_status(c, trial["id"])
        after = c.get("/api/scene").json()
    assert after["nodes"]["desired_path_segments"] > 500
    assert after["nodes"]["trail_segments"] > 50
    assert after["nodes"]["backbone_segments"] == 7  # nodes updated, never added
    assert "completed" in after["status"]


def test_the_viser_page_connects_through_the_api_port_and_draws(server):
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(exist_ok=True)
    with server.client() as c:
        c.post("/api/trials", json={"path": {"kind": "circle"}, "duration_s": 8})
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        logs: list[str] = []
        sockets: list[str] = []
        page.on("console", lambda m: logs.append(m.text))
        page.on("websocket", lambda ws: sockets.append(ws.url))
        page.goto(f"{server.url}/viser/")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not any("Connected!" in m for m in logs):
            page.wait_for_timeout(200)
        page.wait_for_timeout(5000)  # let the scene fade in and draw
        shot = ARTIFACTS / "viser-scene.png"
        page.screenshot(path=str(shot))
        canvas = page.locator("canvas").first
        box = canvas.bounding_box()
        pixels = canvas.screenshot()
        browser.close()
    assert any("Connected!" in m for m in logs), logs[-10:]
    assert sockets and sockets[0].endswith("/viser")  # one port: the API's
    assert box is not None and box["width"] > 600 and box["height"] > 400
    import io

    from PIL import Image  # matplotlib's dependency

    img = np.asarray(Image.open(io.BytesIO(pixels)).convert("L"), dtype=float)
    assert img.std() > 5.0  # the canvas drew something, not a blank rectangle
    assert shot.stat().st_size > 20_000
