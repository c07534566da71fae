"""``create_app(settings)``: the FastAPI app of `vgc serve`."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

import vgc_core

from . import errors
from .routers import analysis, health, paths, recordings, replay, telemetry, trials, viser
from .scene import ArmScene
from .settings import Settings
from .telemetry import TelemetryHub
from .trials import TrialManager
from .web import mount_dashboard

__all__ = ["create_app"]


def create_app(settings: Settings) -> FastAPI:
    """The app with its routers, error handlers and a lifespan that starts the trial
    manager and, on shutdown, aborts a running trial so that its recording is closed."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.hub.bind(asyncio.get_running_loop())
        scene = None
        if settings.scene:  # the geometry comes from the robot process (started already)
            scene = ArmScene(await asyncio.to_thread(lambda: app.state.manager.geometry))
        app.state.scene = scene
        app.state.manager.scene = scene
        yield
        await asyncio.to_thread(app.state.manager.shutdown)
        if scene is not None:
            await asyncio.to_thread(scene.close)

    app = FastAPI(
        title="vgc-lab",
        version=vgc_core.__version__,
        description="Run, record and compare variable-gain control trials on a continuum robot.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.hub = TelemetryHub()
    app.state.manager = TrialManager(settings, app.state.hub)
    errors.install(app)
    for module in (health, trials, paths, recordings, replay, analysis, telemetry, viser):
        app.include_router(module.router)
    mount_dashboard(app)
    return app
