"""``create_app(settings)``: the FastAPI app of `vgc serve`.

In front of every route sits ``security.Guard`` (Host and Origin allowlists, the token
checked before the body, bounded bodies, security headers). The lifespan starts the
robot process and the 3-D scene, and on shutdown aborts a running trial (its recording
is closed), ends the robot process and the worker pool.
"""

from __future__ import annotations

import asyncio
import gc
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

import vgc_core
from vgc_core.recording.index import RecordingIndex

from . import errors
from .docs import document_bodies, mount_docs
from .experiment_models import ExperimentCreate
from .experiments import ExperimentQueue
from .models import RecordingPatch, TrialCreate
from .robot import HEARTBEAT_PERIOD_S
from .routers import (
    analysis,
    experiments,
    health,
    paths,
    recordings,
    replay,
    telemetry,
    trials,
    tune,
    viser,
)
from .scene import ArmScene
from .security import AccessPolicy, Guard
from .settings import Settings
from .telemetry import TelemetryHub
from .trials import TrialManager
from .tuning import TuneCreate, TuneJobs
from .web import mount_dashboard
from .work import WorkPool

__all__ = ["create_app"]


async def _heartbeat(manager: TrialManager) -> None:
    """Tell the robot process, every HEARTBEAT_PERIOD_S, that this event loop runs."""
    while True:
        manager.robot.heartbeat()
        await asyncio.sleep(HEARTBEAT_PERIOD_S)


def create_app(settings: Settings) -> FastAPI:
    """The app with its guard, routers, error handlers and lifespan."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.hub.bind(asyncio.get_running_loop())
        manager: TrialManager = app.state.manager
        # From the event loop itself: if it stalls, the beats stop and the robot process
        # aborts a running trial (server/robot/estop.py).
        heartbeat = asyncio.create_task(_heartbeat(manager), name="robot-heartbeat")
        await asyncio.to_thread(manager.open)  # and the scene, once the geometry is known
        app.state.scene = manager.scene
        app.state.experiments.open()
        # Everything loaded so far lives as long as the server: keep the collector from
        # walking it again in every full collection (one took ~140 ms of the event loop,
        # an emergency stop waiting behind it; bench/bench_estop.py).
        gc.collect()
        gc.freeze()
        try:
            yield
        finally:
            app.state.experiments.hold()
            for job in app.state.tune.list():
                if job.status == "running":
                    app.state.tune.cancel(job.id, "cancelled: the server is shutting down")
            await asyncio.to_thread(manager.shutdown)  # the robot first, then the scene
            await asyncio.to_thread(app.state.experiments.close)
            app.state.work.close()
            heartbeat.cancel()

    app = FastAPI(
        title="vgc-lab",
        version=vgc_core.__version__,
        description=(
            "Run, record and compare variable-gain control trials on a continuum robot. "
            "With a token, every request but reads (GET) and the emergency stop needs it "
            "(`Authorization: Bearer <token>`); POST /api/estop is open to all."
        ),
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.hub = TelemetryHub()
    app.state.manager = TrialManager(settings, app.state.hub,
                                     make_view=ArmScene if settings.scene else None)  # fmt: skip
    app.state.experiments = ExperimentQueue(app.state.manager, settings.recordings,
                                            simulated=settings.backend == "sim")  # fmt: skip
    app.state.index = RecordingIndex(settings.recordings)
    app.state.tune = TuneJobs(app.state.manager, settings.plant, settings.dynamics)
    app.state.work = WorkPool()
    app.state.scene = None
    errors.install(app)
    for module in (health, trials, experiments, tune, paths, recordings, replay, analysis,
                   telemetry, viser):  # fmt: skip
        app.include_router(module.router)
    document_bodies(app, [TrialCreate, ExperimentCreate, RecordingPatch, TuneCreate])
    mount_docs(app)
    mount_dashboard(app)
    policy = AccessPolicy.build(settings.host, settings.port, settings.allowed_hosts,
                                settings.token, max_body_bytes=settings.max_body_bytes,
                                body_timeout_s=settings.body_timeout_s)  # fmt: skip
    app.add_middleware(Guard, policy=policy)
    return app
