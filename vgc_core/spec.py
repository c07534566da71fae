"""A trial described by plain values: what `vgc run` options and the REST API both say.

``TrialSpec`` turns those values into a path, a controller and a duration, with the
paper's gains (Table 2) for whatever the user leaves out. One place decides, so the
command line and the server cannot drift apart.

VG's k1, k2 follow one of three rules (``vg_gains``):

* ``paper`` — Table 2's k1, k2 for the path (the default when none are given);
* ``matched`` — matched to a PID (kp, kd given, else Table 2's PID for the path) at
  |Lambda|_ref, the mean |Lambda| along the trial's plan: k1 = kp |Lambda|_ref,
  k2 = kd / |Lambda|_ref. VG then equals that PID on average and differs only by the
  variation of its gains: the like-for-like comparison (docs/model.md);
* ``explicit`` — the k1, k2 given (the default when they are).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import cast

import numpy as np

from .controllers import ERROR_SOURCES, Controller, PIDGains, ServoSettings, VGGains
from .defaults import DEFAULT_DURATION_S, paper_gains
from .errors import InvalidParameter
from .geometry import Geometry
from .paths import (
    PATH_KINDS,
    CirclePath,
    LinePath,
    Path,
    StepPath,
    WaypointPath,
    default_path,
)
from .planning import TrialPlan
from .plants import Noise
from .sensitivity import sensitivity_norm_batch

__all__ = ["TrialSpec", "VG_GAIN_RULES", "plan_lambda_mean"]

VG_GAIN_RULES = ("paper", "matched", "explicit")

Vec = tuple[float, ...]
_Config4 = tuple[float, float, float, float]
_Vec3 = tuple[float, float, float]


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
    vg_gains: str | None = None
    """VG only: 'paper', 'matched' or 'explicit' (the module docstring); None: explicit
    when k1 or k2 is given, else paper."""
    noise: Noise | None = None
    """Simulator only: this trial's non-idealities in place of the plant's (an
    experiment's repeats differ by its seed); None: the plant as configured."""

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
        if self.noise is not None and not isinstance(self.noise, Noise):
            raise InvalidParameter("noise", self.noise, "a Noise (the simulator's non-idealities)")
        if self.path == "waypoints" and self.points_m is None:
            raise InvalidParameter("points_m", None, "the waypoints of a waypoints path")
        self._check_gain_rule()

    def _check_gain_rule(self) -> None:
        if self.vg_gains is not None and self.vg_gains not in VG_GAIN_RULES:
            raise InvalidParameter("vg_gains", self.vg_gains, " or ".join(VG_GAIN_RULES))
        if self.controller == "pid":
            if self.vg_gains is not None:
                raise InvalidParameter("vg_gains", self.vg_gains, "only with the VG controller")
            wrong, use = ("k1", "k2"), "kp/kd"
        elif self.gain_rule == "matched":
            wrong, use = ("k1", "k2"), "kp/kd (the PID to match) with matched VG gains"
        else:
            wrong, use = ("kp", "kd"), "k1/k2"
        for name in wrong:
            if getattr(self, name) is not None:
                raise InvalidParameter(
                    name, getattr(self, name), f"not for {self.controller}; use {use}"
                )
        if self.gain_rule == "explicit" and (self.k1 is None or self.k2 is None):
            raise InvalidParameter("vg_gains", "explicit", "k1 and k2 given with it")
        if self.vg_gains == "paper" and (self.k1 is not None or self.k2 is not None):
            raise InvalidParameter("vg_gains", "paper", "no k1/k2 (Table 2's are used)")

    @property
    def gain_rule(self) -> str | None:
        """How VG's k1, k2 are set ('paper', 'matched', 'explicit'); None for PID."""
        if self.controller != "vg":
            return None
        if self.vg_gains is not None:
            return self.vg_gains
        return "explicit" if self.k1 is not None or self.k2 is not None else "paper"

    def build_path(self) -> Path:
        """The desired path (raises InvalidParameter on bad values)."""
        kind = self.path
        # The paths check the lengths of what they are given (InvalidParameter), hence
        # the casts from the spec's variable-length tuples.
        if kind == "waypoints":
            assert self.points_m is not None  # __post_init__ requires them for waypoints
            points = cast(tuple[_Vec3, ...], tuple(map(tuple, self.points_m)))
            return WaypointPath(points_m=points, times_s=self.times_s)
        if kind == "step":
            step = StepPath()
            return StepPath(
                start=cast(_Config4, self.start or step.start),
                displacement_m=cast(_Vec3, self.displacement_m or step.displacement_m),
            )
        if kind == "line":
            line = LinePath()
            return LinePath(start=cast(_Config4, self.start or line.start),
                            end=cast(_Config4, self.end or line.end))  # fmt: skip
        if kind == "circle":
            circle = CirclePath()
            radius = circle.radius_m if self.radius_m is None else self.radius_m
            return CirclePath(start=cast(_Config4, self.start or circle.start), radius_m=radius)
        return default_path(kind)

    def build_controller(
        self, geometry: Geometry | None = None, plan: TrialPlan | None = None
    ) -> Controller:
        """PID or VG gains, the paper's for this path where not given. Matched VG gains
        need the trial's plan (and the geometry it was planned with)."""
        settings = ServoSettings(error_source=self.error_source)
        if self.controller == "pid" or self.gain_rule == "matched":
            paper_pid = paper_gains(self.path, "pid")
            pid = PIDGains(kp=_pick(self.kp, paper_pid.kp), ki=_pick(self.ki, paper_pid.ki),
                           kd=_pick(self.kd, paper_pid.kd))  # fmt: skip
            if self.controller == "pid":
                return Controller(pid, settings)
            if plan is None or geometry is None:
                raise InvalidParameter(
                    "vg_gains", "matched", "gains built from the trial's plan (plan it first)"
                )
            lam_ref = plan_lambda_mean(geometry, plan)
            origin = {"rule": "matched", "pid": pid.to_dict(), "lambda_ref": lam_ref}
            return Controller(VGGains.matched_to(pid, lam_ref), settings, gains_from=origin)
        paper = paper_gains(self.path, "vg")
        gains = VGGains(k1=_pick(self.k1, paper.k1), ki=_pick(self.ki, paper.ki),
                        k2=_pick(self.k2, paper.k2))  # fmt: skip
        return Controller(gains, settings, gains_from={"rule": self.gain_rule})

    @property
    def duration(self) -> float:
        """The trial length, s (the path's default when not given)."""
        return DEFAULT_DURATION_S[self.path] if self.duration_s is None else self.duration_s

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _pick(value: float | None, default: float) -> float:
    return default if value is None else value


def plan_lambda_mean(geometry: Geometry, plan: TrialPlan) -> float:
    """The mean |Lambda| along a plan: at each step's planned configuration, for the
    desired moving direction (Eq. 8), as the VG law would see it on a perfect track."""
    norms, _ = sensitivity_norm_batch(geometry, plan.config_desired, plan.direction)
    return float(np.mean(norms))
