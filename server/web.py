"""The dashboard: the static files of ``web/`` served at ``/`` (no build step, no CDN).

The folder is the repository's ``web/`` (an editable install or a checkout) or
``$VGC_WEB_DIR`` (the Docker image copies it there). Files are sent with
``Cache-Control: no-cache`` so a browser revalidates them after an upgrade.
"""

from __future__ import annotations

import os
from pathlib import Path

from fastapi import FastAPI
from starlette.responses import Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

__all__ = ["web_folder", "mount_dashboard"]


def web_folder() -> Path | None:
    """Where the dashboard's files are, or None if this install has none."""
    env = os.environ.get("VGC_WEB_DIR")
    folder = Path(env) if env else Path(__file__).resolve().parents[1] / "web"
    return folder if (folder / "index.html").is_file() else None


class _NoCacheFiles(StaticFiles):
    async def get_response(self, path: str, scope: Scope) -> Response:
        response = await super().get_response(path, scope)
        response.headers["Cache-Control"] = "no-cache"
        return response


def mount_dashboard(app: FastAPI) -> bool:
    """Serve the dashboard at / (after every API route, so those win)."""
    folder = web_folder()
    if folder is None:
        return False
    app.mount("/", _NoCacheFiles(directory=folder, html=True), name="dashboard")
    return True
