"""Every API call the dashboard makes names a route the server has, with that method (a
drift test: renaming a route without the page, or the page without the route, fails
here instead of in a user's browser)."""

from __future__ import annotations

import re
from pathlib import Path

from server.app import create_app
from server.settings import Settings

WEB = Path(__file__).resolve().parents[2] / "web"
CALL = re.compile(r"""api\("([A-Z]+)",\s*[`"](/api/[^`"?]*)""")
BARE = re.compile(r"""[`"](/api/[^`"?]*)[`"?]""")
"""A path in a string that is not an api() call: a link or an EventSource (GET)."""


def _calls() -> set[tuple[str, str]]:
    out = set()
    for js in WEB.glob("*.js"):
        text = js.read_text(encoding="utf-8")
        called = CALL.findall(text)
        out |= set(called)
        paths = {p for _, p in called}
        out |= {("GET", p) for p in BARE.findall(text) if p not in paths}
    return out


def _matches(page_path: str, template: str) -> bool:
    """A page path (``${...}`` for what it fills in) against an OpenAPI template."""
    page = page_path.rstrip("/").split("/")
    route = template.rstrip("/").split("/")
    if len(page) != len(route):
        return False
    for p, r in zip(page, route, strict=True):
        if "${" in p or (r.startswith("{") and r.endswith("}")):
            continue
        if p != r and not re.fullmatch(re.sub(r"\\{[^}]+\\}", "[^/]+", re.escape(r)), p):
            return False
    return True


def test_every_call_of_the_dashboard_is_a_route_of_the_server(tmp_path):
    app = create_app(Settings(recordings=tmp_path, scene=False))
    routes = {(m.upper(), path) for path, ops in app.openapi()["paths"].items() for m in ops}
    calls = _calls()
    assert len(calls) > 25  # the scan found the page's calls
    missing = sorted((m, p) for m, p in calls
                     if not any(m == rm and _matches(p, rp) for rm, rp in routes))  # fmt: skip
    assert not missing, f"the dashboard calls routes the server lacks: {missing}"
