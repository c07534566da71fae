"""A trial described by plain values: what `vgc run` options and the REST API both say.

``TrialSpec`` turns those values into a path, a controller and a duration, with the
paper's gains (Table 2) for whatever the user leaves out. One place decides, so the
command line and the server cannot drift apart.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .controllers import ERROR_SOURCES, Controller, PIDGains, ServoSettings, VGGains
from .defaults import DEFAULT_DURATION_S, paper_gains
from .errors import InvalidParameter
from .paths import (
    PATH_KINDS,
    CirclePath,
    LinePath,
    Path,
    StepPath,
    WaypointPath,
    default_path,
)

__all__ = ["TrialSpec"]

Vec = tuple[float, ...]


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines a trial, with None meaning "the paper's default"."""

    path: str = "circle"
    controller: str = "vg"
    kp: float | None = None
    ki: float | None = None
    kd: float | None = None
    k1: float | None = None
    k2: float | None = None
    duration_s: float | None = None
    rate_hz: float = 1000.0
    error_source: str = "encoder"
    start: Vec | None = None
    """Start configuration for step, line and circle, rad (4)."""
    end: Vec | None = None
    """End configuration of the line, rad (4)."""
    radius_m: float | None = None
    """Circle radius, m."""
    displacement_m: Vec | None = None
    """Step move, m (3)."""
    points_m: tuple[Vec, ...] | None = None
    """Waypoints, m (N x 3)."""
    times_s: Vec | None = None
    """Waypoint times, s (N), optional."""

    def __post_init__(self) -> None:
        if self.path not in PATH_KINDS:
            raise InvalidParameter("path", self.path, "one of " + ", ".join(PATH_KINDS))
        if self.controller not in ("pid", "vg"):
            raise InvalidParameter("controller", self.controller, "pid or vg")
        if self.error_source not in ERROR_SOURCES:
            raise InvalidParameter("error_source", self.error_source, " or ".join(ERROR_SOURCES))
        only = {
            "end": ("line",), "radius_m": ("circle",), "displacement_m": ("step",),
            "points_m": ("waypoints",), "times_s": ("waypoints",),
            "start": ("step", "line", "circle"),
        }  # fmt: skip
        for name, kinds in only.items():
            if getattr(self, name) is not None and self.path not in kinds:
                raise InvalidParameter(
                    name, getattr(self, name), f"only with path {' or '.join(kinds)}"
                )
        if self.path == "waypoints" and self.points_m is None:
            raise InvalidParameter("points_m", None, "the waypoints of a waypoints path")
        wrong = ("k1", "k2") if self.controller == "pid" else ("kp", "kd")
        for name in wrong:
            if getattr(self, name) is not None:
                use = "kp/kd" if self.controller == "pid" else "k1/k2"
                raise InvalidParameter(
                    name, getattr(self, name), f"not for {self.controller}; use {use}"
                )

    def build_path(self) -> Path:
        """The desired path (raises InvalidParameter on bad values)."""
        kind = self.path
        if kind == "waypoints":
            return WaypointPath(points_m=tuple(map(tuple, self.points_m)), times_s=self.times_s)
        if kind == "step":
            base = StepPath()
            return StepPath(
                start=self.start or base.start,
                displacement_m=self.displacement_m or base.displacement_m,
            )
        if kind == "line":
            base = LinePath()
            return LinePath(start=self.start or base.start, end=self.end or base.end)
        if kind == "circle":
            base = CirclePath()
            radius = base.radius_m if self.radius_m is None else self.radius_m
            return CirclePath(start=self.start or base.start, radius_m=radius)
        return default_path(kind)

    def build_controller(self) -> Controller:
        """PID or VG gains, the paper's for this path where not given."""
        paper = paper_gains(self.path, self.controller)
        settings = ServoSettings(error_source=self.error_source)
        if isinstance(paper, PIDGains):
            gains: PIDGains | VGGains = PIDGains(
                kp=_pick(self.kp, paper.kp),
                ki=_pick(self.ki, paper.ki),
                kd=_pick(self.kd, paper.kd),
            )
        else:
            gains = VGGains(
                k1=_pick(self.k1, paper.k1),
                ki=_pick(self.ki, paper.ki),
                k2=_pick(self.k2, paper.k2),
            )
        return Controller(gains, settings)

    @property
    def duration(self) -> float:
        """The trial length, s (the path's default when not given)."""
        return DEFAULT_DURATION_S[self.path] if self.duration_s is None else self.duration_s

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _pick(value: float | None, default: float) -> float:
    return default if value is None else value
