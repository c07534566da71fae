"""From a path to a trial plan: desired configurations and rod lengths at every step.

The desired rod lengths follow the configuration that the minimum-norm inverse
(Eqs. 3-4) reaches when the path is followed sample by sample, with a position
correction at each sample (closed-loop inverse kinematics: psi_{k+1} = psi_k +
J_xpsi^+ (x_{k+1} - x(psi_k)), iterated until the planned tip is within
``ik_tolerance_m`` of the path). Integrating Eq. (4) open-loop drifts off the path;
the correction removes the drift in the tip, and the redundant degree of freedom is
then fixed by the minimum-norm steps themselves. So the planned rods are exactly
l(psi_desired): consistent with the planned tip, with no drift in rod space. (The
line's end configuration is therefore not exactly the paper's [0, pi/24, 0, pi/24];
docs/model.md gives the difference.)

Every path is checked here, before anything moves; the first bad sample is named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import InvalidParameter, UnreachablePath
from .geometry import Geometry
from .kinematics import (
    SINGULAR_SIGMA,
    _chain,
    _chain_scratch,
    _inverse_apply,
    rod_lengths_batch,
    tip_position,
)
from .paths import Path, PathSamples

__all__ = ["Limits", "TrialPlan", "plan_trial", "solve_start_config", "RATE_RANGE_HZ"]

RATE_RANGE_HZ = (10.0, 10000.0)
DURATION_MAX_S = 3600.0
MAX_STEPS = 2_000_000
"""Largest plan (about 33 minutes at 1 kHz, about 0.5 GB of planned arrays)."""


@dataclass(frozen=True)
class Limits:
    """What the planner refuses."""

    max_platform_angle_rad: float = 0.7
    """Largest |alpha| or |beta| of one platform, rad. The paper gives no bound;
    0.7 rad (40 deg a platform, 120 deg a module) is a generous mechanical one that
    admits the paper's own line (which needs 0.62 rad in our geometry)."""
    ik_tolerance_m: float = 1e-6
    """Largest distance between the planned tip and the desired path, m."""
    max_config_step_rad: float = 0.05
    """Largest change of any angle between two control steps, rad."""

    def to_dict(self) -> dict[str, float]:
        return {
            "max_platform_angle_rad": self.max_platform_angle_rad,
            "ik_tolerance_m": self.ik_tolerance_m,
            "max_config_step_rad": self.max_config_step_rad,
        }


@dataclass(frozen=True)
class TrialPlan:
    """Everything the control loop needs from the path, one row per control step."""

    path: Path
    rate_hz: float
    duration_s: float
    t: np.ndarray
    """Time since trial start, s (N,)."""
    x_desired: np.ndarray
    """Desired tip position, m (N, 3)."""
    v_desired: np.ndarray
    """Desired tip velocity, m/s (N, 3)."""
    direction: np.ndarray
    """Unit desired moving direction, defined at rest too (N, 3)."""
    config_desired: np.ndarray
    """Planned configuration, rad (N, 4)."""
    rods_desired: np.ndarray
    """Planned rod lengths l(config_desired), m (N, 6)."""
    min_sigma: float
    """Smallest singular value of J_xpsi met along the plan, m/rad."""

    @property
    def steps(self) -> int:
        return int(self.t.size)

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def start_config(self) -> np.ndarray:
        return self.config_desired[0].copy()


@njit(cache=True)
def _follow(psi0, targets, g, max_iter, tol, psis, resid, sigmas):
    """Closed-loop minimum-norm IK along ``targets`` (N x 3) from psi0."""
    n = int(g[0])
    R, P, dP, aP, dR, Rd, Rdd, q = _chain_scratch(n)
    psi = psi0.copy()
    err = np.zeros(3)
    step = np.zeros(4)
    sig = np.zeros(1)
    t = 2 * n + 1
    for k in range(targets.shape[0]):
        e_norm = 0.0
        for _it in range(max_iter + 1):
            _chain(psi, psi, g, False, R, P, dP, aP, dR, Rd, Rdd, q)
            e_norm = 0.0
            for i in range(3):
                err[i] = targets[k, i] - P[t, i]
                e_norm += err[i] * err[i]
            e_norm = math.sqrt(e_norm)
            _inverse_apply(dP[t], err, step, sig)
            if e_norm <= tol or _it == max_iter:
                break
            for a in range(4):
                psi[a] += step[a]
        for a in range(4):
            psis[k, a] = psi[a]
        resid[k] = e_norm
        sigmas[k] = sig[0]


def _check_rate_duration(rate_hz: float, duration_s: float) -> None:
    lo, hi = RATE_RANGE_HZ
    if (
        isinstance(rate_hz, bool)
        or not isinstance(rate_hz, (int, float))
        or not (math.isfinite(rate_hz) and lo <= rate_hz <= hi)
    ):
        raise InvalidParameter("rate_hz", rate_hz, f"a control rate from {lo:g} to {hi:g} Hz")
    if (
        isinstance(duration_s, bool)
        or not isinstance(duration_s, (int, float))
        or not (math.isfinite(duration_s) and 0 < duration_s <= DURATION_MAX_S)
    ):
        raise InvalidParameter("duration_s", duration_s, f"a duration in (0, {DURATION_MAX_S:g}] s")
    if duration_s * rate_hz < 2:
        raise InvalidParameter("duration_s", duration_s, "at least two control periods")
    if duration_s * rate_hz > MAX_STEPS:
        raise InvalidParameter(
            "duration_s", duration_s,
            f"at most {MAX_STEPS:,} control steps in one trial ({MAX_STEPS / rate_hz:,.0f} s "
            f"at {rate_hz:g} Hz); the plan is held in memory",
        )  # fmt: skip


def _nearest_gap(geometry: Geometry, point: np.ndarray) -> float:
    """Distance from ``point`` to the nearest tip the Newton solve reaches."""
    psis = np.zeros((1, 4))
    resid = np.zeros(1)
    sig = np.zeros(1)
    _follow(_seed(geometry, point), np.asarray(point, float).reshape(1, 3), geometry.packed(),
            200, 1e-12, psis, resid, sig)  # fmt: skip
    return float(resid[0])


def _seed(geometry: Geometry, point: np.ndarray) -> np.ndarray:
    """Both modules bent equally towards ``point`` (the arm's C shape)."""
    x, y = float(point[0]), float(point[1])
    lever = 0.3 * geometry.total_length_m * geometry.platforms_per_module
    return np.array([-y / lever + 1e-3, x / lever + 1e-3, -y / lever, x / lever])


def solve_start_config(
    geometry: Geometry, point_m: np.ndarray, limits: Limits = Limits()
) -> np.ndarray:
    """A configuration whose tip is at ``point_m``, by minimum-norm Newton steps.

    Seeded with both modules bent equally towards the point (the arm's C shape), so
    the answer is the one nearest that shape.
    """
    seed = _seed(geometry, np.asarray(point_m, float))
    psis = np.zeros((1, 4))
    resid = np.zeros(1)
    sig = np.zeros(1)
    _follow(seed, np.asarray(point_m, float).reshape(1, 3), geometry.packed(), 200,
            limits.ik_tolerance_m * 1e-3, psis, resid, sig)  # fmt: skip
    if resid[0] > limits.ik_tolerance_m:
        raise UnreachablePath(
            0, 0.0, tuple(point_m),
            f"the first point is outside the reachable workspace "
            f"(the nearest reachable tip found is {_distance(resid[0])} away)",
        )  # fmt: skip
    return psis[0]


def plan_trial(
    geometry: Geometry,
    path: Path,
    rate_hz: float = 1000.0,
    duration_s: float = 10.0,
    limits: Limits = Limits(),
) -> TrialPlan:
    """Sample ``path`` at the control rate and plan configurations and rod lengths.

    Raises UnreachablePath naming the first sample that leaves the workspace, needs a
    platform angle beyond the limit, or asks the arm to move faster than the limit
    allows in configuration space (what happens near a singular configuration).
    """
    _check_rate_duration(rate_hz, duration_s)
    steps = int(round(duration_s * rate_hz))
    t = np.arange(steps) / rate_hz

    def tip_of(psi: np.ndarray) -> np.ndarray:
        return tip_position(geometry, psi)

    samples: PathSamples = path.sample(t, duration_s, tip_of)
    start = path.start_config()
    if start is None:
        start = solve_start_config(geometry, samples.position[0], limits)
    start = np.asarray(start, dtype=float)
    _check_angles(geometry, start[None, :], samples, limits, start_only=True)

    psis = np.zeros((steps, 4))
    resid = np.zeros(steps)
    sigmas = np.zeros(steps)
    _follow(start, np.ascontiguousarray(samples.position), geometry.packed(), 8,
            limits.ik_tolerance_m * 1e-2, psis, resid, sigmas)  # fmt: skip

    _check_residual(geometry, resid, sigmas, samples, limits)
    _check_angles(geometry, psis, samples, limits)
    _check_steps(psis, samples, limits)
    rods = rod_lengths_batch(geometry, psis)
    return TrialPlan(
        path=path,
        rate_hz=float(rate_hz),
        duration_s=float(duration_s),
        t=t,
        x_desired=samples.position,
        v_desired=samples.velocity,
        direction=samples.direction,
        config_desired=psis,
        rods_desired=rods,
        min_sigma=float(sigmas.min()),
    )


def _distance(metres: float) -> str:
    """A distance for a sentence: micrometres below 1 mm, millimetres above."""
    return f"{metres * 1e6:.1f} um" if metres < 1e-3 else f"{metres * 1000:.2f} mm"


def _refuse(samples: PathSamples, k: int, reason: str) -> UnreachablePath:
    return UnreachablePath(k, float(samples.t[k]), tuple(samples.position[k]), reason)


def _check_residual(
    geometry: Geometry,
    resid: np.ndarray,
    sigmas: np.ndarray,
    samples: PathSamples,
    limits: Limits,
) -> None:
    bad = np.nonzero(resid > limits.ik_tolerance_m)[0]
    if bad.size == 0:
        return
    k = int(bad[0])
    # Is the point itself reachable? Solve for it afresh, away from the path's history.
    gap = _nearest_gap(geometry, samples.position[k])
    if gap <= limits.ik_tolerance_m:
        gap = 0.0
    if sigmas[k] < SINGULAR_SIGMA and gap < 1e-3:
        reason = (
            "the arm is at or near a singular configuration (smallest singular value of "
            f"J_xpsi {sigmas[k]:.2g} m/rad) where the tip cannot move the way the path asks "
            "(the straight arm cannot move along Z)"
        )
        if gap > 0:
            reason += f"; the nearest tip found for this point is {_distance(gap)} away"
    elif gap > 0:
        reason = (
            f"outside the reachable workspace (the nearest reachable tip is {_distance(gap)} away)"
        )
    else:
        reason = (
            "the minimum-norm inverse kinematics cannot follow the path here (it stays "
            f"{_distance(resid[k])} off); the point is reachable from another configuration"
        )
    raise _refuse(samples, k, reason)


def _check_angles(
    geometry: Geometry,
    psis: np.ndarray,
    samples: PathSamples,
    limits: Limits,
    start_only: bool = False,
) -> None:
    over = np.abs(psis) > limits.max_platform_angle_rad
    if not over.any():
        return
    k, j = (int(v) for v in np.argwhere(over)[0])
    name = ("alpha1", "beta1", "alpha2", "beta2")[j]
    where = "the start configuration" if start_only else "the path"
    raise _refuse(
        samples, k,
        f"{where} needs {name} = {psis[k, j]:.3f} rad, beyond the "
        f"+-{limits.max_platform_angle_rad:.3f} rad a platform may bend",
    )  # fmt: skip


def _check_steps(psis: np.ndarray, samples: PathSamples, limits: Limits) -> None:
    jumps = np.max(np.abs(np.diff(psis, axis=0)), axis=1)
    bad = np.nonzero(jumps > limits.max_config_step_rad)[0]
    if bad.size:
        k = int(bad[0]) + 1
        raise _refuse(
            samples, k,
            f"the configuration would have to change by {jumps[k - 1]:.3f} rad in one "
            f"control period (limit {limits.max_config_step_rad:.3f} rad): too fast, or "
            "through a singular configuration",
        )  # fmt: skip
