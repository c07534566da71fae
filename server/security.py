"""Token and origin checks, fit for a lab network.

With a token configured, every request that moves the robot or changes data must
carry it (``Authorization: Bearer <token>`` or ``X-VGC-Token: <token>``); read-only
views need none. WebSocket handshakes from a browser must come from this server's own
origin (the Origin header's host equals the Host header), so a page elsewhere on the
network cannot open them.
"""

from __future__ import annotations

import hmac
from urllib.parse import urlsplit

from fastapi import Request, WebSocket

from .errors import Unauthorized

__all__ = ["require_token", "origin_allowed"]


def require_token(request: Request) -> None:
    """FastAPI dependency of the mutating routes."""
    token = request.app.state.settings.token
    if not token:
        return
    given = request.headers.get("x-vgc-token", "")
    auth = request.headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        given = auth[7:].strip()
    if not given or not hmac.compare_digest(given.encode(), token.encode()):
        raise Unauthorized(
            "this server needs its token for requests that move the robot or change data: "
            "send 'Authorization: Bearer <token>' or 'X-VGC-Token: <token>'"
        )


def origin_allowed(websocket: WebSocket) -> bool:
    """True when the handshake has no Origin (not a browser) or the server's own one."""
    origin = websocket.headers.get("origin")
    if origin is None:
        return True
    host = websocket.headers.get("host", "")
    return urlsplit(origin).netloc.lower() == host.lower()
