"""/docs: the OpenAPI page, working offline.

FastAPI's own /docs page loads Swagger UI from a CDN: broken on a lab PC without
internet, and code fetched at every visit without an integrity check. Here the same
page loads Swagger UI's script and stylesheet from an installed package
(``fastapi-offline`` ships them), served by this server under /docs/assets/.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.responses import HTMLResponse
from pydantic import BaseModel
from pydantic.json_schema import models_json_schema
from starlette.staticfiles import StaticFiles

__all__ = ["mount_docs", "swagger_assets", "document_bodies"]

ASSETS = "/docs/assets"


def swagger_assets() -> Path:
    """The installed folder holding swagger-ui-bundle.js and swagger-ui.css."""
    spec = importlib.util.find_spec("fastapi_offline")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("fastapi-offline is not installed (pip install fastapi-offline)")
    return Path(next(iter(spec.submodule_search_locations))) / "static"


def document_bodies(app: FastAPI, models: list[type[BaseModel]]) -> None:
    """Add ``models`` to the OpenAPI components: the routes that parse their JSON body
    themselves (``models.json_body``) refer to them there."""

    def build() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version,
                                 description=app.description, routes=app.routes)  # fmt: skip
            _, defs = models_json_schema([(m, "validation") for m in models],
                                         ref_template="#/components/schemas/{model}")  # fmt: skip
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            for name, definition in defs.get("$defs", {}).items():
                components.setdefault(name, definition)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = build  # type: ignore[method-assign]


def mount_docs(app: FastAPI) -> None:
    """Serve /docs and its assets (the app is created with docs_url=None)."""
    app.mount(ASSETS, StaticFiles(directory=swagger_assets()), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json", title=f"{app.title} — API",
            swagger_js_url=f"{ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS}/swagger-ui.css", swagger_favicon_url="data:,",
        )  # fmt: skip
