"""The dashboard: the static files of ``web/`` served at ``/`` (no build step, no CDN).

The files are package data of ``server`` (``server/dashboard``, a link to the
repository's ``web/``, copied into the wheel), so a checkout, an editable install and
an installed wheel find them the same way; ``$VGC_WEB_DIR`` overrides. Files are sent
with ``Cache-Control: no-cache`` so a browser revalidates them after an upgrade.
"""

from __future__ import annotations

import logging
import os
from importlib import resources
from pathlib import Path

from fastapi import FastAPI
from starlette.responses import Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

__all__ = ["web_folder", "mount_dashboard"]


def web_folder() -> Path | None:
    """Where the dashboard's files are, or None if this install has none."""
    env = os.environ.get("VGC_WEB_DIR")
    folder = Path(env) if env else Path(str(resources.files("server") / "dashboard"))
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
        logging.getLogger("vgc.web").warning(
            "no dashboard files found (package data server/dashboard, or $VGC_WEB_DIR): "
            "the API runs, / has no page"
        )
        return False
    app.mount("/", _NoCacheFiles(directory=folder, html=True), name="dashboard")
    return True
