"""WS /api/telemetry: live samples (decimated) and trial status changes."""

from __future__ import annotations

import asyncio
import contextlib

from fastapi import APIRouter, WebSocket

router = APIRouter(tags=["telemetry"])


@router.websocket("/api/telemetry")
async def telemetry(websocket: WebSocket, rate: float = 30.0) -> None:
    """JSON messages: {"type": "status", "trial": ...} on every change, and
    {"type": "sample", t, x_desired, x_actual, error_m, config, lambda_norm, kp, kd, S}
    at ``rate`` Hz (at most 100) while a trial runs. A viewer that cannot keep up is
    disconnected (close code 1013) rather than slowing the loop."""
    if not 0.1 <= rate <= 1000:
        await websocket.close(code=1008, reason="rate must be from 0.1 to 100 Hz")
        return
    await websocket.accept()
    hub = websocket.app.state.hub
    viewer = hub.add(rate)

    async def pump() -> None:
        while True:
            await websocket.send_json(await viewer.queue.get())

    async def listen() -> None:
        while (await websocket.receive())["type"] != "websocket.disconnect":
            pass

    tasks = {asyncio.ensure_future(pump()), asyncio.ensure_future(listen()),
             asyncio.ensure_future(viewer.dropped.wait())}  # fmt: skip
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        hub.remove(viewer)
    if viewer.dropped.is_set():
        with contextlib.suppress(Exception):
            await websocket.close(code=1013, reason="too slow: dropped")
