"""``vgc serve``: the FastAPI server with the controller (simulation backend by default)."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from types import FrameType

from .backend_options import add_backend_options
from .output import fail
from .plant_options import SimulatedPlant, add_plant_options, is_default, plant_from_args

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
        "--token-file", metavar="FILE",
        help="file holding the token required for every request but reads and the "
             "emergency stop (default: $VGC_TOKEN; keep the file readable by you only)",
    )  # fmt: skip
    p.add_argument("--token", help=argparse.SUPPRESS)  # visible in `ps`: use the two above
    p.add_argument(
        "--allowed-host", action="append", default=[], metavar="NAME",
        help="a host name the server answers to besides localhost and IP addresses "
             "(repeatable; e.g. the lab PC's name); any other Host is refused",
    )  # fmt: skip
    p.add_argument("--body-timeout", type=float, default=30.0, metavar="S",
                   help="a request body must arrive within S seconds (default 30)")  # fmt: skip
    p.add_argument("--heartbeat-timeout", type=float, default=2.0, metavar="S",
                   help="the robot process aborts a running trial when the server has "
                        "not said it is alive for S seconds (default 2)")  # fmt: skip
    p.add_argument(
        "--no-scene",
        dest="scene",
        action="store_false",
        help="do not run the viser 3-D scene (headless, scripted experiments)",
    )
    p.set_defaults(handler=execute)


def _token(args: argparse.Namespace) -> str | None:
    """From --token-file, else $VGC_TOKEN; --token still works but says why not to."""
    from vgc_core import InvalidParameter

    if args.token_file:
        try:
            text = Path(args.token_file).read_text(encoding="utf-8").strip()
        except OSError as err:
            why = f"a readable file ({err.strerror or err})"
            raise InvalidParameter("token_file", args.token_file, why) from None
        if not text:
            raise InvalidParameter("token_file", args.token_file, "a file holding the token")
        return text
    if args.token:
        sys.stderr.write("vgc serve: warning: --token is visible to every user of this "
                         "machine (ps); use $VGC_TOKEN or --token-file\n")  # fmt: skip
        return args.token
    return os.environ.get("VGC_TOKEN") or None


def execute(args: argparse.Namespace) -> int:
    # Imported here: `vgc run` and friends must not pay for the web stack.
    from server.app import create_app
    from server.settings import Settings
    from vgc_core import InvalidParameter

    try:
        plant, dynamics = plant_from_args(args)
        simulated: SimulatedPlant = (
            {} if is_default(plant, dynamics) else {"plant": plant, "dynamics": dynamics}
        )
        settings = Settings(
            host=args.host, port=args.port, backend=args.backend, recordings=args.recordings,
            token=_token(args), serial_port=args.serial_port, watchdog_ms=args.watchdog_ms,
            reply_timeout_ms=args.reply_timeout_ms, scene=args.scene,
            rod_speed_limit=args.rod_speed_limit, allowed_hosts=tuple(args.allowed_host),
            tracker=args.tracker, tracker_config=args.tracker_config,
            body_timeout_s=args.body_timeout, heartbeat_timeout_s=args.heartbeat_timeout,
            **simulated,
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
    app = create_app(settings)
    _serve(app, settings)
    return 0


def _serve(app, settings) -> None:
    """uvicorn, with the robot stopped first on SIGTERM/SIGINT (before uvicorn waits
    for open connections) and a bounded grace time for those connections."""
    import uvicorn

    from server.realtime import raise_web_process

    app.state.web_priority = raise_web_process()

    class Server(uvicorn.Server):
        def handle_exit(self, sig: int, frame: FrameType | None) -> None:
            try:
                name = signal.Signals(sig).name
            except ValueError:
                name = f"signal {sig}"
            app.state.experiments.hold()  # no next trial of an experiment
            app.state.manager.emergency_stop(f"the server is shutting down ({name})")
            super().handle_exit(sig, frame)

    # A WebSocket client that stops reading (a frozen tab, a stuck script) stops answering
    # pings: it is dropped after PING_S + PING_S seconds, long before its kernel buffers
    # fill. Nothing it does can slow the control loop (see server/telemetry.py).
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level="warning",
                            ws="auto", ws_ping_interval=PING_S, ws_ping_timeout=PING_S,
                            timeout_graceful_shutdown=settings.shutdown_grace_s)  # fmt: skip
    Server(config).run()


def _plant_note(settings) -> str:
    if settings.plant is None and settings.dynamics is None:
        return ""
    kind = settings.plant.kind if settings.plant is not None else "direct"
    return f", plant {kind}"
