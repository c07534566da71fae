"""What the trial form needs before anything moves: the paper's defaults, CSV waypoints
parsed with line-numbered errors, and a plan preview that refuses unreachable paths."""

from __future__ import annotations

import math

from fastapi import APIRouter, Request

from vgc_core import InvalidParameter, plan_trial
from vgc_core.controllers import GAIN_MAX
from vgc_core.defaults import DEFAULT_DURATION_S, PAPER_GAINS
from vgc_core.paths import PATH_KINDS, default_path, parse_waypoints_csv
from vgc_core.planning import DURATION_MAX_S, RATE_RANGE_HZ

from ..errors import ErrorBody
from ..models import TrialCreate
from .trials import spec_from

router = APIRouter(prefix="/api", tags=["paths"])
PREVIEW_POINTS = 1000
CSV_MAX_BYTES = 5_000_000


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
        },  # fmt: skip
    }


@router.post("/waypoints/parse", responses={422: {"model": ErrorBody}},
             openapi_extra={"requestBody": {"content": {"text/csv": {"schema": {"type": "string"}}},
                                            "required": True}})  # fmt: skip
async def parse_waypoints(request: Request) -> dict[str, object]:
    """A waypoints CSV (header x,y,z or t,x,y,z; metres, seconds) as points for a
    trial; a bad file gets the line and what was wrong."""
    body = await request.body()
    if len(body) > CSV_MAX_BYTES:
        raise InvalidParameter("waypoints", f"{len(body)} bytes", f"at most {CSV_MAX_BYTES} bytes")
    path = parse_waypoints_csv(body.decode("utf-8", errors="replace"))
    return {"points_m": [list(p) for p in path.points_m],
            "times_s": None if path.times_s is None else list(path.times_s),
            "count": len(path.points_m)}  # fmt: skip


@router.post("/plan", responses={422: {"model": ErrorBody}})
def plan(body: TrialCreate, request: Request) -> dict[str, object]:
    """Plan a trial without running it: the desired tip path (at most 1000 points), its
    length and duration, or the reason it cannot run (unreachable, bad values)."""
    spec = spec_from(body)
    spec.build_controller()  # gains are checked too
    plan = plan_trial(request.app.state.manager.geometry, spec.build_path(),
                      spec.rate_hz, spec.duration)  # fmt: skip
    stride = max(1, int(math.ceil(plan.steps / PREVIEW_POINTS)))
    x = plan.x_desired
    pts = [*x[::stride].tolist(), x[-1].tolist()]
    length = float(sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False)))
    return {"x_desired": pts, "duration_s": plan.duration_s, "steps": plan.steps,
            "length_m": length, "start_config": plan.start_config.tolist()}  # fmt: skip
