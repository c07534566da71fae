"""Pydantic models of the REST API, named by role (TrialCreate, TrialPublic, ...)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from vgc_core.paths import WAYPOINTS_MAX
from vgc_core.plants import Noise
from vgc_core.spec import TrialSpec

__all__ = [
    "Finite", "GainsIn", "PathIn", "NoiseIn", "TrialCreate", "TrialPublic", "ResultPublic",
    "RecordingPublic", "RobotPublic", "HealthPublic", "SensitivityPublic", "WorkspacePublic",
    "ReplayOpen", "ReplayChange", "EstopPublic", "json_body",
]  # fmt: skip


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError("must be a finite number (not NaN or infinity)")
    return value


Finite = Annotated[float, AfterValidator(_finite)]


class _Strict(BaseModel):
    # No coercion: true is not a duration and "1000" is not a rate.
    model_config = ConfigDict(extra="forbid", strict=True)


class PathIn(_Strict):
    """The desired path; leave fields out for the paper's version of the path."""

    kind: Literal["step", "line", "circle", "spiral", "waypoints"] = "circle"
    start: list[Finite] | None = Field(
        None,
        min_length=4,
        max_length=4,
        description="start configuration, rad (step, line, circle)",
    )
    end: list[Finite] | None = Field(None, min_length=4, max_length=4, description="line end, rad")
    radius_m: Finite | None = Field(None, description="circle radius, m")
    displacement_m: list[Finite] | None = Field(None, min_length=3, max_length=3,
                                                description="step move, m")  # fmt: skip
    points_m: list[Annotated[list[Finite], Field(min_length=3, max_length=3)]] | None = Field(
        None, min_length=2, max_length=WAYPOINTS_MAX, description="waypoints, m"
    )
    times_s: list[Finite] | None = Field(None, description="waypoint times, s")


class GainsIn(_Strict):
    """Gains; leave out any to get the paper's (Table 2) for the path."""

    kp: Finite | None = None
    ki: Finite | None = None
    kd: Finite | None = None
    k1: Finite | None = None
    k2: Finite | None = None


class NoiseIn(_Strict):
    """The simulator's non-idealities for this trial, in place of the plant's own (an
    experiment sets them per repeat so that repeats differ); refused on a real robot."""

    disturbance_n: Finite = Field(0.0, ge=0, description="sinusoidal force on each rod, N")
    disturbance_hz: Finite = Field(2.0, gt=0, description="its frequency, Hz")
    encoder_counts_per_m: Finite = Field(0.0, ge=0, description="encoder counts per m (0: ideal)")
    tip_noise_m: Finite = Field(0.0, ge=0, description="tip-sensor noise, standard deviation, m")
    seed: int = Field(0, ge=0, lt=2**31, description="seed of the disturbance phases and the noise")

    def to_noise(self) -> Noise:
        return Noise(**self.model_dump())


class TrialCreate(_Strict):
    """A trial to run: the same options as `vgc run`."""

    path: PathIn = PathIn()
    controller: Literal["pid", "vg"] = "vg"
    gains: GainsIn = GainsIn()
    duration_s: Finite | None = Field(None, description="trial length, s (default per path)")
    rate_hz: Finite = Field(1000.0, description="control rate, Hz")
    error_source: Literal["encoder", "task"] = "encoder"
    record: bool = True
    vg_gains: Literal["paper", "matched", "explicit"] | None = Field(
        None,
        description="VG's k1, k2: 'paper' (Table 2; the default without k1/k2), 'matched' "
        "(to the PID kp/kd given, or Table 2's, at the plan's mean |Lambda|: VG then equals "
        "that PID on average, the like-for-like comparison) or 'explicit' (k1, k2 given)",
    )
    noise: NoiseIn | None = Field(
        None, description="simulator only: this trial's noise and its seed (None: the plant's)"
    )

    def to_spec(self) -> TrialSpec:
        """The core's TrialSpec (the CLI builds the same object from its options)."""
        p, g = self.path, self.gains
        tup = lambda v: None if v is None else tuple(v)  # noqa: E731
        return TrialSpec(
            path=p.kind, controller=self.controller, kp=g.kp, ki=g.ki, kd=g.kd, k1=g.k1,
            k2=g.k2, duration_s=self.duration_s, rate_hz=self.rate_hz,
            error_source=self.error_source, start=tup(p.start), end=tup(p.end),
            radius_m=p.radius_m, displacement_m=tup(p.displacement_m),
            points_m=None if p.points_m is None else tuple(tuple(q) for q in p.points_m),
            times_s=tup(p.times_s), vg_gains=self.vg_gains,
            noise=None if self.noise is None else self.noise.to_noise(),
        )  # fmt: skip


def json_body(model: type[BaseModel]) -> dict[str, object]:
    """``openapi_extra`` of a route that reads its JSON body itself (in a worker
    process: parsing 2 MB on the event loop would hold up the emergency stop), so that
    the OpenAPI still shows the body's schema (docs.py adds the model's components)."""
    ref = {"$ref": f"#/components/schemas/{model.__name__}"}
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": ref}}}}


class ResultPublic(BaseModel):
    """How a finished trial went (the same object `vgc run --json` prints)."""

    status: str
    reason: str
    steps: int
    duration_s: float
    mean_S: float | None
    mean_S_osc: float | None = None
    """Mean oscillation index, m^2: S with each window's straight-line trend removed."""
    rms_error_m: float | None
    max_error_m: float | None
    lambda_norm: dict[str, float] | None
    kp: dict[str, float] | None
    kd: dict[str, float] | None
    controller: dict[str, object]
    path: dict[str, object]
    backend: str
    rate_hz: float
    recording: str | None
    pacing_ms: dict[str, float] | None = None


class TrialPublic(BaseModel):
    """A trial as the API shows it."""

    id: str
    status: Literal[
        "planning", "running", "stopping", "completed", "stopped", "aborted", "rejected"
    ]
    progress: float
    """Fraction of the planned steps done (0..1)."""
    created_at: str
    spec: dict[str, object]
    recording: str | None
    """File name of its recording in the recordings folder."""
    result: ResultPublic | None
    message: str | None = None
    """What the last command did to it (e.g. 'stop requested while planning: ...')."""
    labels: dict[str, str] | None = None
    """An experiment's trial: experiment id, condition label and repeat."""


class EstopPublic(BaseModel):
    """What an emergency stop did."""

    outputs_zeroed: bool
    """The robot process confirmed that it commanded zero to every motor (False: it did
    not confirm in time and was killed, so the serial port closed and the board's
    watchdog stops the motors)."""
    message: str
    trial: TrialPublic | None
    """The trial it aborted (planning or running), if any."""
    requested_ns: int
    """When the server received the request (CLOCK_MONOTONIC, ns)."""
    received_ns: int | None
    """When the robot process received it (CLOCK_MONOTONIC, ns)."""
    zeroed_ns: int | None
    """When the robot process had zeroed the outputs (CLOCK_MONOTONIC, ns)."""


class RecordingPublic(BaseModel):
    name: str
    start_time: str
    duration_s: float | None
    backend: str
    controller: str
    path_kind: str
    mean_S: float | None
    mean_S_osc: float | None = None
    """None also for files written before S_osc existed."""
    status: str
    steps: int | None
    size_bytes: int
    problem: str | None
    experiment: str | None = None
    """The experiment it belongs to, if any."""
    condition: str | None = None
    """Its condition's label in that experiment."""
    notes: str = ""
    tags: list[str] = []


class RecordingPatch(_Strict):
    """A recording's notes and tags (leave one out to keep it)."""

    notes: str | None = Field(None, max_length=10_000)
    tags: list[str] | None = Field(None, max_length=20, description="1-40 characters each")


class RobotPublic(BaseModel):
    backend: str
    geometry: dict[str, object]
    description: dict[str, object]
    state: Literal["idle", "running"]
    config: list[float]
    """Current configuration, rad."""
    trial_id: str | None
    robot_process: dict[str, object]
    """The process that runs the loop: pid, the scheduling it obtained ('SCHED_FIFO 10',
    'nice -10' or 'normal'), blocks the viewers missed, restarts after a crash."""


class HealthPublic(BaseModel):
    status: Literal["ok"]
    version: str
    backend: str
    telemetry_viewers: int
    """Telemetry WebSockets open now."""
    telemetry_dropped: int
    """Telemetry viewers disconnected (close code 1013) for not keeping up."""
    web_priority: str
    """The web process's scheduling: 'nice -5' when permitted (its event loop carries the
    emergency stop), else 'normal'."""


class SensitivityPublic(BaseModel):
    config: list[float]
    direction: list[float]
    lambda_: list[float] = Field(alias="lambda")
    lambda_norm: float

    model_config = ConfigDict(populate_by_name=True)


class WorkspacePublic(BaseModel):
    direction: list[float]
    tips: list[list[float]]
    lambda_norm: list[float]


class ReplayOpen(_Strict):
    """POST /api/replay: what to show in the 3-D scene instead of the robot."""

    recordings: list[str] = Field(min_length=1, max_length=2,
                                  description="one or two recording names")  # fmt: skip
    t: Finite = 0.0
    speed: Finite = 1.0
    playing: bool = False


class ReplayChange(_Strict):
    """PATCH /api/replay: scrub, play or pause, or change speed (fields left out stay)."""

    t: Finite | None = None
    speed: Finite | None = Field(None, description="0.1 to 10 (x real time)")
    playing: bool | None = None
