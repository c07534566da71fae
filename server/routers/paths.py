"""What the trial form needs before anything moves: the paper's defaults, CSV waypoints
parsed with line-numbered errors, and a plan preview that refuses unreachable paths."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

from vgc_core import InvalidParameter
from vgc_core.controllers import GAIN_MAX
from vgc_core.defaults import DEFAULT_DURATION_S, PAPER_GAINS
from vgc_core.paths import PATH_KINDS, WAYPOINTS_MAX, default_path
from vgc_core.planning import DURATION_MAX_S, RATE_RANGE_HZ

from .. import jobs
from ..errors import ErrorBody
from ..models import TrialCreate, json_body

router = APIRouter(prefix="/api", tags=["paths"])
CSV_MAX_BYTES = 1_500_000
"""A waypoints CSV (about 30,000 lines; the list itself is capped at WAYPOINTS_MAX)."""


@router.get("/defaults")
def defaults() -> dict[str, object]:
    """Per path kind: the paper's gains (Table 2) for PID and VG, the default duration
    and the default path parameters; and the limits the server enforces."""
    paths = {}
    for kind in PATH_KINDS:
        pid, vg = PAPER_GAINS[kind]
        paths[kind] = {
            "pid": {"kp": pid.kp, "ki": pid.ki, "kd": pid.kd},
            "vg": {"k1": vg.k1, "ki": vg.ki, "k2": vg.k2},
            "duration_s": DEFAULT_DURATION_S[kind],
            "path": None if kind == "waypoints" else default_path(kind).to_dict(),
        }
    return {
        "paths": paths,
        "limits": {
            "rate_hz": list(RATE_RANGE_HZ),
            "duration_s": [0.0, DURATION_MAX_S],
            "gain": [0.0, GAIN_MAX],
            "csv_bytes": CSV_MAX_BYTES,
            "waypoints": WAYPOINTS_MAX,
        },  # fmt: skip
    }


@router.post("/waypoints/parse", response_model=dict[str, object],
             responses={422: {"model": ErrorBody}},
             openapi_extra={"requestBody": {"content": {"text/csv": {"schema": {"type": "string"}}},
                                            "required": True}})  # fmt: skip
async def parse_waypoints(request: Request) -> Response:
    """A waypoints CSV (header x,y,z or t,x,y,z; metres, seconds) as points for a
    trial; a bad file gets the line and what was wrong."""
    body = await request.body()
    if len(body) > CSV_MAX_BYTES:
        raise InvalidParameter(
            "waypoints", f"{len(body):,} bytes", f"at most {CSV_MAX_BYTES:,} bytes"
        )
    return _json(await request.app.state.work.run(jobs.parse_csv, body))


@router.post("/plan", responses={422: {"model": ErrorBody}, 503: {"model": ErrorBody}},
             openapi_extra=json_body(TrialCreate))  # fmt: skip
async def plan(request: Request) -> Response:
    """Plan a trial without running it (the body is a ``TrialCreate``): the desired tip
    path (at most 1000 points), its length and duration, or the reason it cannot run
    (unreachable, bad values). Parsed and planned in a worker process, so a long plan
    never delays the emergency stop."""
    geometry = request.app.state.manager.geometry
    body = await request.body()
    return _json(await request.app.state.work.run(jobs.plan_preview, geometry, body))


def _json(body: bytes) -> Response:
    return Response(body, media_type="application/json")
