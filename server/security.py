"""Who may talk to the server, and how much: the ASGI guard in front of every route.

The server drives a robot, so the network is hostile input. ``Guard`` runs before any
handler, on every HTTP request and WebSocket handshake, and refuses:

* **a foreign Host** (DNS rebinding: a page on ``evil.example`` whose name resolves to
  127.0.0.1 reaches a loopback server with ``Host: evil.example``). Allowed: the
  loopback names, the bound address, the names given with ``--allowed-host``, and IP
  literals (a rebinding attack needs a name). 403 ``host_not_allowed``.
* **a foreign Origin** (a page elsewhere using the visitor's browser): a browser
  request or WebSocket must come from this server's own origin, scheme included.
  403 ``origin_not_allowed``.
* **a missing or wrong token** when the server has one, on every request that is not a
  plain read (GET/HEAD), checked from the headers before a byte of the body is read.
  401 ``unauthorized``.
* **a body that is too big or too slow**: beyond ``max_body_bytes`` (413
  ``body_too_large``; a Content-Length above it is refused before reading) or not
  complete within ``body_timeout_s`` (408 ``body_timeout``).

The emergency stop (``POST /api/estop``) is exempt from all four, by design: anyone who
can reach the port can stop the robot, never start or change anything
(docs/safety.md). Every HTTP answer also carries the security headers of
``security_headers``.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

import orjson

__all__ = ["AccessPolicy", "Guard", "ESTOP_PATH", "LOOPBACK_NAMES"]

ESTOP_PATH = "/api/estop"
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
_READS = frozenset({"GET", "HEAD"})
_DEFAULT_PORTS = {"http": 80, "https": 443, "ws": 80, "wss": 443}

Scope = dict[str, Any]
Receive = Callable[[], Awaitable[dict[str, Any]]]
Send = Callable[[dict[str, Any]], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

# The dashboard's own files: no inline script or style, no other host; the API's JSON
# needs none of it. viser's page and Swagger UI carry inline scripts, so they get only
# the frame and sniffing rules.
STRICT_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; frame-src 'self'; frame-ancestors 'self'; base-uri 'none'; "
    "form-action 'self'; object-src 'none'"
)
FRAME_ONLY_CSP = "frame-ancestors 'self'; base-uri 'none'; object-src 'none'"
_RELAXED_PREFIXES = ("/viser", "/docs", "/redoc")


def security_headers(path: str) -> list[tuple[bytes, bytes]]:
    """The headers every HTTP answer carries (CSP by path)."""
    csp = FRAME_ONLY_CSP if path.startswith(_RELAXED_PREFIXES) else STRICT_CSP
    return [
        (b"content-security-policy", csp.encode()),
        (b"x-content-type-options", b"nosniff"),
        (b"referrer-policy", b"no-referrer"),
        (b"x-frame-options", b"SAMEORIGIN"),
        (b"cross-origin-opener-policy", b"same-origin"),
    ]


def _split_host(value: str) -> tuple[str, int | None] | None:
    """'name:port', '[::1]:port' or 'name' as (lowercase host, port); None if malformed."""
    try:
        parts = urlsplit("//" + value)
        host, port = parts.hostname, parts.port
    except ValueError:
        return None
    if not host:
        return None
    return host.lower(), port


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class AccessPolicy:
    """What the guard lets in; built once from the server's settings."""

    port: int
    allowed_hosts: frozenset[str]
    """Lowercase host names (and addresses) this server answers to."""
    configured_hosts: frozenset[str] = frozenset()
    """The names given by the operator (``--allowed-host``): pages served under them
    (e.g. by a TLS proxy in front) are trusted on any scheme and port."""
    token: str | None = None
    max_body_bytes: int = 2_000_000
    body_timeout_s: float = 30.0

    @classmethod
    def build(cls, bind_host: str, port: int, extra_hosts: Iterable[str] = (),
              token: str | None = None, **limits: Any) -> AccessPolicy:  # fmt: skip
        configured = {h.strip().lower().strip("[]") for h in extra_hosts} - {""}
        names = {*LOOPBACK_NAMES, *configured}
        if bind_host not in ("0.0.0.0", "::", ""):
            names.add(bind_host.lower().strip("[]"))
        return cls(port=port, allowed_hosts=frozenset(names),
                   configured_hosts=frozenset(configured), token=token, **limits)  # fmt: skip

    def host_allowed(self, host: str) -> bool:
        return host in self.allowed_hosts or _is_ip(host)

    def origin_allowed(self, origin: str, host: tuple[str, int | None], scheme: str) -> bool:
        """A browser's Origin is allowed when it is this server's own page: the scheme
        the request came in on with the (already checked) Host's name and port, or a
        loopback name on our port; or any page under a name the operator configured."""
        try:
            parts = urlsplit(origin)
            o_host, o_port, o_scheme = (parts.hostname or "").lower(), parts.port, parts.scheme
        except ValueError:
            return False
        if o_scheme not in ("http", "https") or not o_host:
            return False
        if o_host in self.configured_hosts:
            return True
        if o_scheme != scheme:
            return False
        o_port = o_port or _DEFAULT_PORTS[o_scheme]
        h_host, h_port = host
        if (o_host, o_port) == (h_host, h_port or _DEFAULT_PORTS[scheme]):
            return True
        return o_host in self.allowed_hosts and o_port == self.port

    def token_ok(self, headers: dict[bytes, bytes]) -> bool:
        if not self.token:
            return True
        given = headers.get(b"x-vgc-token", b"")
        auth = headers.get(b"authorization", b"")
        if auth[:7].lower() == b"bearer ":
            given = auth[7:].strip()
        return bool(given) and hmac.compare_digest(given, self.token.encode())


class _BodyTooLarge(Exception):
    pass


class _BodyTimeout(Exception):
    pass


class Guard:
    """The ASGI middleware that applies an ``AccessPolicy`` (see the module docstring)."""

    def __init__(self, app: ASGIApp, policy: AccessPolicy) -> None:
        self.app = app
        self.policy = policy

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        path = scope.get("path", "")
        send = _with_headers(send, path) if kind == "http" else send
        if kind == "http" and path == ESTOP_PATH and scope.get("method") == "POST":
            await self.app(scope, _replay(b"", receive), send)  # open to all; body never read
            return
        refusal = self._refusal(scope)
        if refusal is not None:
            await _refuse(scope, receive, send, *refusal)
            return
        if kind == "websocket" or scope.get("method") in _READS:
            await self.app(scope, receive, send)
            return
        await self._with_bounded_body(scope, receive, send)

    def _refusal(self, scope: Scope) -> tuple[int, str, str] | None:
        policy = self.policy
        headers = dict(scope.get("headers") or [])
        raw_host = headers.get(b"host", b"").decode("latin-1")
        host = _split_host(raw_host)
        if host is None or not policy.host_allowed(host[0]):
            allowed = ", ".join(sorted(policy.allowed_hosts))
            return 403, "host_not_allowed", (
                f"Host {_excerpt(raw_host)!r} is not allowed: this server answers to {allowed} "
                "and IP addresses (add names with vgc serve --allowed-host NAME)"
            )  # fmt: skip
        origin = headers.get(b"origin")
        if origin is not None and origin != b"null":
            text = origin.decode("latin-1")
            scheme = "https" if scope.get("scheme") in ("https", "wss") else "http"
            if not policy.origin_allowed(text, host, scheme):
                return 403, "origin_not_allowed", (
                    f"Origin {_excerpt(text)!r} is not allowed: only pages served by this "
                    "server may use it (the emergency stop is open to all)"
                )  # fmt: skip
        elif origin == b"null" and scope["type"] == "websocket":
            return 403, "origin_not_allowed", "Origin 'null' is not allowed"
        method = scope.get("method")
        if scope["type"] == "http" and method not in _READS and not policy.token_ok(headers):
            return 401, "unauthorized", (
                "this server needs its token for every request but reads and the emergency "
                "stop: send 'Authorization: Bearer <token>' or 'X-VGC-Token: <token>'"
            )  # fmt: skip
        return None

    async def _with_bounded_body(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Read the whole body first, within the size and time limits, then hand it to
        the app: no handler ever waits on a slow client or sees an oversized body."""
        limit = self.policy.max_body_bytes
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None:
            length = int(declared) if declared.isdigit() else -1
            if length < 0:
                await _answer(
                    send, 400, "invalid_request", "the Content-Length header is not a number"
                )
                return
            if length > limit:
                await _answer(send, 413, "body_too_large", _too_large(length, limit))
                return
        try:
            body = await self._read_body(receive, limit)
        except _BodyTooLarge as err:
            await _answer(send, 413, "body_too_large", _too_large(err.args[0], limit))
            return
        except _BodyTimeout:
            await _answer(send, 408, "body_timeout", (
                f"the request body did not arrive within {self.policy.body_timeout_s:g} s"
            ))  # fmt: skip
            return
        if body is None:
            return  # the client went away
        await self.app(scope, _replay(body, receive), send)

    async def _read_body(self, receive: Receive, limit: int) -> bytes | None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.policy.body_timeout_s
        body = bytearray()
        while True:
            try:
                message = await asyncio.wait_for(receive(), max(deadline - loop.time(), 0.001))
            except TimeoutError:
                raise _BodyTimeout from None
            if message["type"] == "http.disconnect":
                return None
            body += message.get("body", b"")
            if len(body) > limit:
                raise _BodyTooLarge(len(body))
            if not message.get("more_body", False):
                return bytes(body)


def _too_large(size: int, limit: int) -> str:
    return (
        f"the request body ({size:,} bytes or more) is too large: at most {limit:,} bytes "
        "(a waypoint list has its own cap, see GET /api/defaults)"
    )


def _excerpt(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[:limit] + "..."


def _replay(body: bytes, receive: Receive) -> Receive:
    """A receive that gives the app the body read already, then the real channel
    (where only a disconnect can come)."""
    given = False

    async def replayed() -> dict[str, Any]:
        nonlocal given
        if given:
            return await receive()
        given = True
        return {"type": "http.request", "body": body, "more_body": False}

    return replayed


def _with_headers(send: Send, path: str) -> Send:
    extra = security_headers(path)

    async def wrapped(message: dict[str, Any]) -> None:
        if message["type"] == "http.response.start":
            names = {k.lower() for k, _ in message.get("headers", [])}
            headers = list(message.get("headers", []))
            headers += [(k, v) for k, v in extra if k not in names]
            message = {**message, "headers": headers}
        await send(message)

    return wrapped


async def _answer(send: Send, status: int, code: str, message: str) -> None:
    body = orjson.dumps({"error": code, "message": message})
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})  # fmt: skip
    await send({"type": "http.response.body", "body": body})


async def _refuse(scope: Scope, receive: Receive, send: Send, status: int, code: str,
                  message: str) -> None:  # fmt: skip
    if scope["type"] == "websocket":
        # Closing before accepting makes the server answer the handshake with 403.
        await send({"type": "websocket.close", "code": 1008, "reason": message[:120]})
        return
    await _answer(send, status, code, message)
