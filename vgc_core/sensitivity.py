"""Velocity sensitivity (paper Eq. 8) and its maps over the workspace (Fig. 3).

Lambda = x_dot / ||l_dot|| with l_dot = J_lpsi J_xpsi^+ x_dot (Eq. 4). For a unit
moving direction d the tip velocity is d, so Lambda = d / ||J_lpsi J_xpsi^+ d|| and
|Lambda| = 1 / ||J_lpsi J_xpsi^+ d||: tip metres per metre of rod travel. It depends
on the configuration and on the direction.

Sensitivity uses the exact Moore-Penrose inverse of Eq. (3), not the damped one the
inverse kinematics uses: approaching a singularity along a lost direction the rods
must move ever faster, so |Lambda| -> 0, and exactly at the singularity a direction
outside the range of J_xpsi gets |Lambda| = 0 (the limit). At the straight arm
(psi = 0) this is the Z direction; X and Y stay finite there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ._linalg import sym3_eig
from .errors import InvalidParameter
from .geometry import CONFIG_DIM, RODS, Geometry
from .kinematics import ChainWork, _chain, _chain_scratch, _config, _configs, _rods

__all__ = [
    "Sensitivity",
    "velocity_sensitivity",
    "sensitivity_norm_batch",
    "WorkspaceMap",
    "workspace_map",
    "direction_vector",
]

_RANK_TOL = 1e-12  # eigenvalues of J J^T below this fraction of the largest are zero
_RANGE_TOL = 1e-9  # a direction component this small in a lost direction is ignored
_CHOL_TOL = 1e-8  # Cholesky pivots below this fraction of trace(J J^T): use the eigen path


@njit(cache=True)
def _singular_solve(a00, a01, a02, a11, a12, a22, direction):
    """(ok, q) with q = (J J^T)^+ direction by the eigen-decomposition of J J^T (given by
    its upper triangle), near a singularity; ok is False when the direction needs
    motion along a lost direction of J_xpsi.

    A function of its own, not inlined: its scratch arrays are then allocated per call.
    Inlined into a numba ``prange`` loop they were hoisted out of it and shared by the
    threads (numba's allocation hoisting), one of the two races that made the parallel
    batch score VG wrongly.
    """
    a = np.empty((3, 3))
    a[0, 0], a[0, 1], a[0, 2] = a00, a01, a02
    a[1, 0], a[1, 1], a[1, 2] = a01, a11, a12
    a[2, 0], a[2, 1], a[2, 2] = a02, a12, a22
    w = np.empty(3)
    v = np.empty((3, 3))
    sym3_eig(a, w, v)
    wmax = max(w[0], max(w[1], w[2]))
    q0 = q1 = q2 = 0.0
    for e in range(3):
        z = v[0, e] * direction[0] + v[1, e] * direction[1] + v[2, e] * direction[2]
        if w[e] <= _RANK_TOL * wmax:
            if abs(z) > _RANGE_TOL:
                return False, 0.0, 0.0, 0.0
            continue
        coef = z / w[e]
        q0 += v[0, e] * coef
        q1 += v[1, e] * coef
        q2 += v[2, e] * coef
    return True, q0, q1, q2


@njit(cache=True, inline="always")
def _sensitivity(jx, jl, direction, lam_out):
    """|Lambda| for a unit ``direction`` (3); writes Lambda (3) into lam_out.

    Returns 0 when the direction needs motion along a lost direction of J_xpsi.
    Well-conditioned J J^T (the common case) is solved by a 3x3 Cholesky in
    registers; near a singularity the eigen-decomposition decides what is lost.
    """
    a00 = a01 = a02 = a11 = a12 = a22 = 0.0
    for c in range(4):
        x, y, z = jx[0, c], jx[1, c], jx[2, c]
        a00 += x * x
        a01 += x * y
        a02 += x * z
        a11 += y * y
        a12 += y * z
        a22 += z * z
    trace = a00 + a11 + a22
    ok = trace > 0.0
    q0 = q1 = q2 = 0.0
    if ok:
        l00 = math.sqrt(a00) if a00 > 0.0 else 0.0
        ok = l00 * l00 > _CHOL_TOL * trace
    if ok:
        l10 = a01 / l00
        l20 = a02 / l00
        p11 = a11 - l10 * l10
        ok = p11 > _CHOL_TOL * trace
    if ok:
        l11 = math.sqrt(p11)
        l21 = (a12 - l20 * l10) / l11
        p22 = a22 - l20 * l20 - l21 * l21
        ok = p22 > _CHOL_TOL * trace
    if ok:
        l22 = math.sqrt(p22)
        y0 = direction[0] / l00
        y1 = (direction[1] - l10 * y0) / l11
        y2 = (direction[2] - l20 * y0 - l21 * y1) / l22
        q2 = y2 / l22
        q1 = (y1 - l21 * q2) / l11
        q0 = (y0 - l10 * q1 - l20 * q2) / l00
    else:
        ok, q0, q1, q2 = _singular_solve(a00, a01, a02, a11, a12, a22, direction)
        if not ok:
            for i in range(3):
                lam_out[i] = 0.0
            return 0.0
    ss = 0.0
    for j in range(6):
        ldot = 0.0
        for c in range(4):
            ldot += jl[j, c] * (jx[0, c] * q0 + jx[1, c] * q1 + jx[2, c] * q2)
        ss += ldot * ldot
    if ss <= 0.0:
        for i in range(3):
            lam_out[i] = 0.0
        return 0.0
    norm = 1.0 / math.sqrt(ss)
    for i in range(3):
        lam_out[i] = direction[i] * norm
    return norm


@njit(cache=True)
def _sensitivity_batch(psis, g, directions, norms, tips):
    # Serial on purpose: see kinematics._tip_batch.
    R, P, dP, aP, dR, Rd, Rdd, q = _chain_scratch(int(g[0]))
    length = np.zeros(6)
    jl = np.zeros((6, 4))
    lam = np.zeros(3)
    t = P.shape[0] - 1
    for b in range(psis.shape[0]):
        _chain(psis[b], psis[b], g, False, R, P, dP, aP, dR, Rd, Rdd, q)
        _rods(psis[b], g, length, jl)
        for i in range(3):
            tips[b, i] = P[t, i]
        norms[b] = _sensitivity(dP[t], jl, directions[b], lam)


@dataclass(frozen=True)
class Sensitivity:
    """Velocity sensitivity at one configuration for one moving direction."""

    vector: np.ndarray
    """Lambda (Eq. 8): the unit direction scaled by |Lambda| (dimensionless, 3)."""
    norm: float
    """|Lambda|: tip speed per unit of rod speed (dimensionless)."""
    direction: np.ndarray
    """The unit moving direction it was computed for (3)."""

    def to_dict(self) -> dict[str, object]:
        return {
            "lambda": self.vector.tolist(),
            "lambda_norm": self.norm,
            "direction": self.direction.tolist(),
        }


_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def direction_vector(direction: object) -> np.ndarray:
    """A unit direction from 'x', 'y', 'z', '-x', ... or three numbers."""
    if isinstance(direction, str):
        key = direction.strip().lower()
        sign = -1.0 if key.startswith("-") else 1.0
        key = key.lstrip("+-")
        if key in _AXES:
            return sign * np.array(_AXES[key])
        try:
            values: object = [float(p) for p in direction.split(",")]
        except ValueError:
            raise InvalidParameter(
                "direction", direction, "x, y, z (optionally signed) or 'dx,dy,dz'"
            ) from None
    else:
        values = direction
    arr = np.asarray(values, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise InvalidParameter("direction", str(direction), "three finite numbers dx, dy, dz")
    norm = float(np.linalg.norm(arr))
    if not math.isfinite(norm) or norm > 1e100:
        raise InvalidParameter("direction", direction, "a vector of moderate size (|d| < 1e100)")
    if norm < 1e-12:
        raise InvalidParameter("direction", direction, "a non-zero vector")
    return arr / norm


def velocity_sensitivity(geometry: Geometry, psi: object, direction: object) -> Sensitivity:
    """Lambda (Eq. 8) at configuration ``psi`` for motion along ``direction``."""
    cfg = _config(psi)
    d = direction_vector(direction)
    work = ChainWork(geometry.platforms_per_module)
    g = geometry.packed()
    _chain(cfg, cfg, g, False, work.R, work.P, work.dP, work.aP, work.dR, work.Rd, work.Rdd,
           work.q)  # fmt: skip
    length = np.zeros(RODS)
    jl = np.zeros((RODS, CONFIG_DIM))
    _rods(cfg, g, length, jl)
    lam = np.zeros(3)
    norm = _sensitivity(work.dP[-1], jl, d, lam)
    return Sensitivity(vector=lam, norm=float(norm), direction=d)


def sensitivity_norm_batch(
    geometry: Geometry, psis: object, direction: object
) -> tuple[np.ndarray, np.ndarray]:
    """|Lambda| and tip positions for N configurations, one direction or N directions.

    Returns (norms (N,), tips (N, 3)).
    """
    arr = _configs(psis)
    dirs = np.asarray(direction, dtype=float) if not isinstance(direction, str) else None
    if dirs is not None and dirs.ndim == 2:
        if dirs.shape != (arr.shape[0], 3):
            raise InvalidParameter("direction", dirs.shape, "shape (3,) or (N, 3)")
        norms_ = np.linalg.norm(dirs, axis=1, keepdims=True)
        if np.any(norms_ < 1e-12) or not np.all(np.isfinite(dirs)):
            raise InvalidParameter("direction", "zero or non-finite rows", "non-zero vectors")
        directions = np.ascontiguousarray(dirs / norms_)
    else:
        directions = np.tile(direction_vector(direction), (arr.shape[0], 1))
    norms = np.zeros(arr.shape[0])
    tips = np.zeros((arr.shape[0], 3))
    _sensitivity_batch(arr, geometry.packed(), directions, norms, tips)
    return norms, tips


@dataclass(frozen=True)
class WorkspaceMap:
    """|Lambda| for one moving direction over a grid of configurations (Fig. 3)."""

    direction: np.ndarray
    """Unit moving direction (3)."""
    configs: np.ndarray
    """The configurations evaluated, rad (N, 4)."""
    tips: np.ndarray
    """Tip position of each configuration, m (N, 3)."""
    lambda_norm: np.ndarray
    """|Lambda| at each configuration (N,)."""


def workspace_map(
    geometry: Geometry,
    direction: object,
    points_per_axis: int = 9,
    angle_limit_rad: float = math.pi / 12,
    plane: str | None = None,
) -> WorkspaceMap:
    """|Lambda| along ``direction`` over a regular grid of configurations.

    The grid spans [-angle_limit, angle_limit] on every angle (points_per_axis^4
    configurations), or with ``plane='xz'`` only beta1, beta2 (alpha = 0: the arm
    bends in the X-Z plane, as in the paper's Figs. 3 and 8), with ``plane='yz'``
    only alpha1, alpha2. The straight configuration is on every grid with an odd
    number of points per axis.
    """
    if not isinstance(points_per_axis, int) or not 2 <= points_per_axis <= 201:
        raise InvalidParameter("points_per_axis", points_per_axis, "an integer from 2 to 201")
    if not 0 < angle_limit_rad <= math.pi / 2:
        raise InvalidParameter("angle_limit_rad", angle_limit_rad, "a number in (0, pi/2]")
    axis = np.linspace(-angle_limit_rad, angle_limit_rad, points_per_axis)
    zero = np.zeros(1)
    if plane is None:
        grids = [axis, axis, axis, axis]
    elif plane == "xz":
        grids = [zero, axis, zero, axis]
    elif plane == "yz":
        grids = [axis, zero, axis, zero]
    else:
        raise InvalidParameter("plane", plane, "None, 'xz' or 'yz'")
    mesh = np.meshgrid(*grids, indexing="ij")
    configs = np.stack([m.ravel() for m in mesh], axis=1)
    d = direction_vector(direction)
    norms, tips = sensitivity_norm_batch(geometry, configs, d)
    return WorkspaceMap(direction=d, configs=configs, tips=tips, lambda_norm=norms)
