"""/viser/: the 3-D scene's page and WebSocket, through the API's own port.

viser serves only at "/" on its own loopback port, and its page derives the WebSocket
address from its own URL, so the page served at /viser/ connects to /viser. This relay
echoes the ``viser-v<version>`` subprotocol (viser closes with 1002 on a version
mismatch) and forwards frames and close codes both ways. The Host and Origin checks of
``security.Guard`` apply to it as to every socket.
"""

from __future__ import annotations

import asyncio
import contextlib
from pathlib import Path

import viser
import websockets
from fastapi import APIRouter, WebSocket
from fastapi.responses import FileResponse, RedirectResponse

router = APIRouter(include_in_schema=False)
INDEX = Path(viser.__file__).parent / "client" / "build" / "index.html"


@router.get("/viser")
def viser_redirect() -> RedirectResponse:
    return RedirectResponse("/viser/")


@router.get("/viser/")
def viser_page() -> FileResponse:
    """viser's client (one self-contained page from the viser wheel: no internet needed)."""
    return FileResponse(INDEX, media_type="text/html", headers={"Cache-Control": "no-cache"})


async def _relay(websocket: WebSocket) -> None:
    offered = websocket.scope.get("subprotocols", [])
    chosen = next((p for p in offered if p.startswith("viser-v")), None)
    port = websocket.app.state.scene.port
    try:
        upstream = await websockets.connect(
            f"ws://127.0.0.1:{port}", subprotocols=[chosen] if chosen else None,
            max_size=None, compression=None, open_timeout=10,
        )  # fmt: skip
    except (OSError, websockets.InvalidHandshake):
        await websocket.close(code=1011, reason="the 3-D scene is not available")
        return
    await websocket.accept(subprotocol=chosen)

    async def browser_to_scene() -> None:
        while True:
            msg = await websocket.receive()
            if msg["type"] == "websocket.disconnect":
                await upstream.close(msg.get("code", 1000))
                return
            data = msg.get("bytes")
            await upstream.send(data if data is not None else msg.get("text", ""))

    async def scene_to_browser() -> None:
        try:
            async for data in upstream:
                if isinstance(data, bytes):
                    await websocket.send_bytes(data)
                else:
                    await websocket.send_text(data)
        finally:
            code = upstream.close_code or 1000
            with contextlib.suppress(Exception):
                await websocket.close(code=code if code != 1006 else 1011)

    tasks = {asyncio.ensure_future(browser_to_scene()), asyncio.ensure_future(scene_to_browser())}
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        with contextlib.suppress(Exception):
            await upstream.close()


@router.websocket("/viser")
async def viser_socket(websocket: WebSocket) -> None:
    await _relay(websocket)


@router.websocket("/viser/")
async def viser_socket_slash(websocket: WebSocket) -> None:
    await _relay(websocket)
