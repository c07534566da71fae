"""``vgc serve``: the FastAPI server with the controller (simulation backend by default)."""

from __future__ import annotations

import argparse
import os
import sys

from vgc_core import InvalidParameter

from .backend_options import add_backend_options
from .output import fail
from .plant_options import add_plant_options, is_default, plant_from_args

PING_S = 5.0
"""WebSocket keepalive: ping every PING_S seconds, drop a client that has not answered
within PING_S more."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="start the server (REST API, telemetry)",
                       description="Start the vgc-lab server on one port.")  # fmt: skip
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    add_backend_options(p)
    add_plant_options(p)
    p.add_argument("--recordings", default="recordings", metavar="DIR", help="recordings folder")
    p.add_argument(
        "--token", default=os.environ.get("VGC_TOKEN") or None,
        help="required for requests that move the robot or change data (default: $VGC_TOKEN)",
    )  # fmt: skip
    p.add_argument(
        "--no-scene",
        dest="scene",
        action="store_false",
        help="do not run the viser 3-D scene (headless, scripted experiments)",
    )
    p.set_defaults(handler=execute)


def execute(args: argparse.Namespace) -> int:
    # Imported here: `vgc run` and friends must not pay for the web stack.
    import uvicorn

    from server.app import create_app
    from server.settings import Settings

    try:
        plant, dynamics = plant_from_args(args)
        simulated = {} if is_default(plant, dynamics) else {"plant": plant, "dynamics": dynamics}
        settings = Settings(
            host=args.host, port=args.port, backend=args.backend, recordings=args.recordings,
            token=args.token, serial_port=args.serial_port, watchdog_ms=args.watchdog_ms,
            reply_timeout_ms=args.reply_timeout_ms, scene=args.scene,
            rod_speed_limit=args.rod_speed_limit, **simulated,
        )  # fmt: skip
    except InvalidParameter as err:
        return fail(str(err))
    shown = "localhost" if settings.host in ("127.0.0.1", "::1") else settings.host
    base = f"http://{shown}:{settings.port}"
    sys.stderr.write(
        f"vgc-lab on {base}/ (backend {settings.backend}{_plant_note(settings)}, recordings in "
        f"{settings.recordings})\n"
        f"  REST API  {base}/api   (OpenAPI: {base}/docs)\n"
        f"  3-D scene {base}/viser/\n"
    )
    # A WebSocket client that stops reading (a frozen tab, a stuck script) stops answering
    # pings: it is dropped after PING_S + PING_S seconds, long before its kernel buffers
    # fill. Nothing it does can slow the control loop (see server/telemetry.py).
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="warning",
                ws="auto", ws_ping_interval=PING_S, ws_ping_timeout=PING_S)  # fmt: skip
    return 0


def _plant_note(settings) -> str:
    if settings.plant is None and settings.dynamics is None:
        return ""
    kind = settings.plant.kind if settings.plant is not None else "direct"
    return f", plant {kind}"
