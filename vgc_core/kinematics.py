"""Forward kinematics, rod lengths, their exact Jacobians and the inverse mapping.

Eq. (1) J_lpsi = dl/dpsi and Eq. (2) J_xpsi = dx/dpsi are computed analytically by
propagating derivatives along the chain of platforms (forward-mode differentiation
written out by hand), never by finite differences. Eq. (3)-(4), the minimum-norm
inverse, is ``min_norm_inverse``; near a singularity it switches smoothly to damped
least squares (see its docstring), because Eq. (3) itself has no inverse there: at the
straight configuration psi = 0 the arm cannot move along Z and J_xpsi J_xpsi^T loses
rank.

Frames: platform k (1-based, k = 1..2n) has its centre ``P[k]`` and rotation ``R[k]``;
index 0 is the base disk, index 2n + 1 the tip. ``R[k] = R[k-1] Q(alpha_i, beta_i)`` with
``Q = Rx(alpha) Ry(beta)`` and ``P[k] = P[k-1] + h_i R[k-1] e_z``.

The compiled kernels (names starting with ``_``) are the single implementation used
everywhere: by the public functions below, by the batched versions, and by the
simulator's and controllers' inner loops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import geometry as _g
from ._linalg import mm3, mm3_add, sym3_eig
from .errors import InvalidParameter
from .geometry import CONFIG_DIM, RODS, Geometry

__all__ = [
    "ArmFrames",
    "tip_position",
    "tip_jacobian",
    "rod_lengths",
    "rod_jacobian",
    "arm_frames",
    "rod_polylines",
    "min_norm_inverse",
    "rod_velocity",
    "tip_position_batch",
    "tip_jacobian_batch",
    "rod_lengths_batch",
    "rod_jacobian_batch",
    "SINGULAR_SIGMA",
    "DLS_DAMPING",
]

SINGULAR_SIGMA = 0.01
"""Smallest singular value of J_xpsi (m/rad) below which the inverse is damped."""
DLS_DAMPING = 0.01
"""Damping (m/rad) that damped least squares reaches at an exact singularity."""


# --------------------------------------------------------------------------- kernels


@njit(cache=True, inline="always")
def _rot(a: float, b: float, q: np.ndarray) -> None:
    """q[0..5] = Q, dQ/da, dQ/db, d2Q/da2, d2Q/dadb, d2Q/db2 for Q = Rx(a) Ry(b)."""
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    # Q
    q[0, 0, 0], q[0, 0, 1], q[0, 0, 2] = cb, 0.0, sb
    q[0, 1, 0], q[0, 1, 1], q[0, 1, 2] = sa * sb, ca, -sa * cb
    q[0, 2, 0], q[0, 2, 1], q[0, 2, 2] = -ca * sb, sa, ca * cb
    # dQ/da
    q[1, 0, 0], q[1, 0, 1], q[1, 0, 2] = 0.0, 0.0, 0.0
    q[1, 1, 0], q[1, 1, 1], q[1, 1, 2] = ca * sb, -sa, -ca * cb
    q[1, 2, 0], q[1, 2, 1], q[1, 2, 2] = sa * sb, ca, -sa * cb
    # dQ/db
    q[2, 0, 0], q[2, 0, 1], q[2, 0, 2] = -sb, 0.0, cb
    q[2, 1, 0], q[2, 1, 1], q[2, 1, 2] = sa * cb, 0.0, sa * sb
    q[2, 2, 0], q[2, 2, 1], q[2, 2, 2] = -ca * cb, 0.0, -ca * sb
    # d2Q/da2
    q[3, 0, 0], q[3, 0, 1], q[3, 0, 2] = 0.0, 0.0, 0.0
    q[3, 1, 0], q[3, 1, 1], q[3, 1, 2] = -sa * sb, -ca, sa * cb
    q[3, 2, 0], q[3, 2, 1], q[3, 2, 2] = ca * sb, -sa, -ca * cb
    # d2Q/dadb
    q[4, 0, 0], q[4, 0, 1], q[4, 0, 2] = 0.0, 0.0, 0.0
    q[4, 1, 0], q[4, 1, 1], q[4, 1, 2] = ca * cb, 0.0, ca * sb
    q[4, 2, 0], q[4, 2, 1], q[4, 2, 2] = sa * cb, 0.0, sa * sb
    # d2Q/db2
    q[5, 0, 0], q[5, 0, 1], q[5, 0, 2] = -cb, 0.0, -sb
    q[5, 1, 0], q[5, 1, 1], q[5, 1, 2] = -sa * sb, 0.0, sa * cb
    q[5, 2, 0], q[5, 2, 1], q[5, 2, 2] = ca * sb, 0.0, -ca * cb


@njit(cache=True)
def _chain_scratch(n):
    """Fresh scratch arrays of ``_chain`` for n platforms per module:
    (R, P, dP, aP, dR, Rd, Rdd, q)."""
    frames = 2 * n + 1
    return (
        np.zeros((frames, 3, 3)), np.zeros((frames + 1, 3)), np.zeros((frames + 1, 3, 4)),
        np.zeros((frames + 1, 3)), np.zeros((frames, 4, 3, 3)), np.zeros((frames, 3, 3)),
        np.zeros((frames, 3, 3)), np.zeros((2, 8, 3, 3)),
    )  # fmt: skip


class ChainWork:
    """Scratch arrays of ``_chain`` for a geometry with ``n`` platforms per module."""

    def __init__(self, n: int) -> None:
        self.R, self.P, self.dP, self.aP, self.dR, self.Rd, self.Rdd, self.q = _chain_scratch(n)


@njit(cache=True)
def _chain(psi, dpsi, g, with_bias, R, P, dP, aP, dR, Rd, Rdd, q):
    """Positions of every platform and the tip, their Jacobians and bias accelerations.

    Fills ``P[k]`` (3), ``dP[k]`` = dP[k]/dpsi (3x4) and, when ``with_bias``,
    ``aP[k]`` = d2P[k]/dt2 at zero psi_ddot (the velocity-product term J_dot psi_dot
    used for Coriolis and centrifugal forces), for k = 0 (base) .. 2n (top disk) and
    2n + 1 (tip). ``R[k]`` are the disk rotations.
    """
    n = int(g[_g.G_PLATFORMS])
    frames = 2 * n
    _rot(psi[0], psi[1], q[0])
    _rot(psi[2], psi[3], q[1])
    for i in range(3):
        for j in range(3):
            R[0, i, j] = 1.0 if i == j else 0.0
            Rd[0, i, j] = 0.0
            Rdd[0, i, j] = 0.0
            for c in range(4):
                dR[0, c, i, j] = 0.0
    for i in range(3):
        P[0, i] = 0.0
        aP[0, i] = 0.0
        for c in range(4):
            dP[0, i, c] = 0.0
    qd = q[0, 6]  # scratch slots of q
    qdd = q[0, 7]
    for k in range(1, frames + 1):
        mod = 0 if k <= n else 1
        h = g[_g.G_H1] if mod == 0 else g[_g.G_H2]
        qm = q[mod]
        ca = 2 * mod  # column of alpha_mod in psi
        # position of disk k: on top of the strut fixed to disk k-1
        for i in range(3):
            P[k, i] = P[k - 1, i] + h * R[k - 1, i, 2]
            for c in range(4):
                dP[k, i, c] = dP[k - 1, i, c] + h * dR[k - 1, c, i, 2]
        # rotation of disk k and its derivatives (module 1's disks do not depend on
        # module 2's angles: those columns stay zero)
        mm3(R[k - 1], qm[0], R[k])
        for c in range(2 * mod + 2):
            mm3(dR[k - 1, c], qm[0], dR[k, c])
        for c in range(2 * mod + 2, 4):
            for i in range(3):
                for j in range(3):
                    dR[k, c, i, j] = 0.0
        mm3_add(R[k - 1], qm[1], 1.0, dR[k, ca])
        mm3_add(R[k - 1], qm[2], 1.0, dR[k, ca + 1])
        if with_bias:
            a_dot = dpsi[ca]
            b_dot = dpsi[ca + 1]
            for i in range(3):
                aP[k, i] = aP[k - 1, i] + h * Rdd[k - 1, i, 2]
                for j in range(3):
                    qd[i, j] = qm[1, i, j] * a_dot + qm[2, i, j] * b_dot
                    qdd[i, j] = (
                        qm[3, i, j] * a_dot * a_dot
                        + 2.0 * qm[4, i, j] * a_dot * b_dot
                        + qm[5, i, j] * b_dot * b_dot
                    )
            mm3(Rd[k - 1], qm[0], Rd[k])
            mm3_add(R[k - 1], qd, 1.0, Rd[k])
            mm3(Rdd[k - 1], qm[0], Rdd[k])
            mm3_add(Rd[k - 1], qd, 2.0, Rdd[k])
            mm3_add(R[k - 1], qdd, 1.0, Rdd[k])
    # tip: offset along the top disk's normal
    t = frames + 1
    off = g[_g.G_TIP]
    for i in range(3):
        P[t, i] = P[frames, i] + off * R[frames, i, 2]
        for c in range(4):
            dP[t, i, c] = dP[frames, i, c] + off * dR[frames, c, i, 2]
        if with_bias:
            aP[t, i] = aP[frames, i] + off * Rdd[frames, i, 2]


@njit(cache=True)
def _rods(psi, g, length, jac):
    """Rod lengths l (6) and J_lpsi = dl/dpsi (6x4) into ``length`` and ``jac``.

    A rod's segment between two disks of module i runs from its hole a on the lower
    disk to the same hole on the upper disk: v = h e_z + Q a - a (lower disk frame).
    """
    n = g[_g.G_PLATFORMS]
    r = g[_g.G_ROD_R]
    for j in range(6):
        length[j] = 0.0
        for c in range(4):
            jac[j, c] = 0.0
    for mod in range(2):
        a, b = psi[2 * mod], psi[2 * mod + 1]
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        h = g[_g.G_H1] if mod == 0 else g[_g.G_H2]
        first = 0 if mod == 0 else 3  # module 1's disks carry all six rods
        for j in range(first, 6):
            phase = g[_g.G_PHASE1] if j < 3 else g[_g.G_PHASE2]
            phi = phase + (j % 3) * (2.0 * math.pi / 3.0)
            ax, ay = r * math.cos(phi), r * math.sin(phi)
            # Q a, dQ/da a, dQ/db a  (a has no z component)
            qx, qy, qz = cb * ax, sa * sb * ax + ca * ay, -ca * sb * ax + sa * ay
            dax, day, daz = 0.0, ca * sb * ax - sa * ay, sa * sb * ax + ca * ay
            dbx, dby, dbz = -sb * ax, sa * cb * ax, -ca * cb * ax
            vx, vy, vz = qx - ax, qy - ay, h + qz
            s = math.sqrt(vx * vx + vy * vy + vz * vz)
            length[j] += n * s
            jac[j, 2 * mod] += n * (vx * dax + vy * day + vz * daz) / s
            jac[j, 2 * mod + 1] += n * (vx * dbx + vy * dby + vz * dbz) / s


@njit(cache=True)
def _inverse_apply(jx, v, out, sigma_min_out):
    """out = J^+ v (4) with J = jx (3x4); Eq. (3) away from singularities.

    Minimum-norm solution out = J^T (J J^T + rho^2 I)^-1 v with rho = 0 while the
    smallest singular value sigma of J is at least SINGULAR_SIGMA, and
    rho^2 = (1 - (sigma / SINGULAR_SIGMA)^2) DLS_DAMPING^2 below it (damped least
    squares that fades in continuously). Writes sigma into sigma_min_out[0].
    """
    a = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for c in range(4):
                s += jx[i, c] * jx[j, c]
            a[i, j] = s
    w = np.empty(3)
    vec = np.empty((3, 3))
    sym3_eig(a, w, vec)
    mu = min(w[0], min(w[1], w[2]))
    sigma = math.sqrt(max(mu, 0.0))
    sigma_min_out[0] = sigma
    rho2 = 0.0
    if sigma < SINGULAR_SIGMA:
        ratio = sigma / SINGULAR_SIGMA
        rho2 = (1.0 - ratio * ratio) * DLS_DAMPING * DLS_DAMPING
    # q = V diag(1 / (w + rho2)) V^T v
    q0 = 0.0
    q1 = 0.0
    q2 = 0.0
    for e in range(3):
        z = vec[0, e] * v[0] + vec[1, e] * v[1] + vec[2, e] * v[2]
        d = max(w[e], 0.0) + rho2
        coef = z / d if d > 1e-300 else 0.0
        q0 += vec[0, e] * coef
        q1 += vec[1, e] * coef
        q2 += vec[2, e] * coef
    for c in range(4):
        out[c] = jx[0, c] * q0 + jx[1, c] * q1 + jx[2, c] * q2


@njit(cache=True)
def _fk_point(psi, g, tip, jx, work_P, work_dP, work_aP, R, dR, Rd, Rdd, q):
    """Tip position (3) and J_xpsi (3x4) for one configuration."""
    _chain(psi, psi, g, False, R, work_P, work_dP, work_aP, dR, Rd, Rdd, q)
    t = work_P.shape[0] - 1
    for i in range(3):
        tip[i] = work_P[t, i]
        for c in range(4):
            jx[i, c] = work_dP[t, i, c]


@njit(cache=True)
def _tip_batch(psis, g, tips, jxs):
    # Serial on purpose: numba's prange hoists scratch allocations out of the loop, and
    # threads sharing them gave wrong results; serial costs about 1 us a configuration.
    R, P, dP, aP, dR, Rd, Rdd, q = _chain_scratch(int(g[_g.G_PLATFORMS]))
    for b in range(psis.shape[0]):
        _fk_point(psis[b], g, tips[b], jxs[b], P, dP, aP, R, dR, Rd, Rdd, q)


@njit(cache=True)
def _rods_batch(psis, g, lengths, jacs):
    for b in range(psis.shape[0]):
        _rods(psis[b], g, lengths[b], jacs[b])


# ------------------------------------------------------------------- public wrappers


@dataclass(frozen=True)
class ArmFrames:
    """Every disk frame of the arm at one configuration (for drawing it).

    ``positions[k]`` (m) and ``rotations[k]`` (3x3, columns are the disk's axes in the
    base frame) for k = 0 (base disk) .. 2n (top disk); ``tip`` is the tip point.
    """

    positions: np.ndarray
    rotations: np.ndarray
    tip: np.ndarray


def _config(psi: object, name: str = "psi") -> np.ndarray:
    arr = np.asarray(psi, dtype=float)
    if arr.shape != (CONFIG_DIM,):
        raise InvalidParameter(name, psi, "four angles [alpha1, beta1, alpha2, beta2] in rad")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameter(name, psi, "finite angles in rad")
    return arr


def _configs(psis: object) -> np.ndarray:
    arr = np.asarray(psis, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != CONFIG_DIM:
        raise InvalidParameter("psis", arr.shape, "an array of shape (N, 4)")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameter("psis", "non-finite values", "finite angles in rad")
    return np.ascontiguousarray(arr)


def _full_chain(geometry: Geometry, psi: np.ndarray) -> ChainWork:
    work = ChainWork(geometry.platforms_per_module)
    _chain(
        psi, psi, geometry.packed(), False, work.R, work.P, work.dP, work.aP,
        work.dR, work.Rd, work.Rdd, work.q,
    )  # fmt: skip
    return work


def tip_position(geometry: Geometry, psi: object) -> np.ndarray:
    """Tip position x(psi) in the base frame, m (shape 3)."""
    work = _full_chain(geometry, _config(psi))
    return work.P[-1].copy()


def tip_jacobian(geometry: Geometry, psi: object) -> np.ndarray:
    """J_xpsi = dx/dpsi (Eq. 2), m/rad, shape (3, 4)."""
    work = _full_chain(geometry, _config(psi))
    return work.dP[-1].copy()


def rod_lengths(geometry: Geometry, psi: object) -> np.ndarray:
    """Lengths of the 6 rods from the base disk, m (rods 0-2 module 1, 3-5 module 2)."""
    length = np.zeros(RODS)
    _rods(_config(psi), geometry.packed(), length, np.zeros((RODS, CONFIG_DIM)))
    return length


def rod_jacobian(geometry: Geometry, psi: object) -> np.ndarray:
    """J_lpsi = dl/dpsi (Eq. 1), m/rad, shape (6, 4)."""
    jac = np.zeros((RODS, CONFIG_DIM))
    _rods(_config(psi), geometry.packed(), np.zeros(RODS), jac)
    return jac


def arm_frames(geometry: Geometry, psi: object) -> ArmFrames:
    """Positions and rotations of every disk and the tip point."""
    work = _full_chain(geometry, _config(psi))
    return ArmFrames(positions=work.P[:-1].copy(), rotations=work.R.copy(), tip=work.P[-1].copy())


def rod_polylines(geometry: Geometry, psi: object) -> np.ndarray:
    """Each rod as the polyline through its holes on the disks it passes, m.

    Shape (6, 2n + 1, 3). Module-1 rods end at module 1's top disk; their remaining
    points repeat that end point so the array stays rectangular.
    """
    frames = arm_frames(geometry, psi)
    n = geometry.platforms_per_module
    r = geometry.rod_radius_m
    angles = geometry.rod_angles_rad()
    out = np.zeros((RODS, 2 * n + 1, 3))
    for j, phi in enumerate(angles):
        hole = np.array([r * np.cos(phi), r * np.sin(phi), 0.0])
        last = n if j < 3 else 2 * n
        for k in range(2 * n + 1):
            kk = min(k, last)
            out[j, k] = frames.positions[kk] + frames.rotations[kk] @ hole
    return out


def min_norm_inverse(jx: np.ndarray, xdot: np.ndarray) -> np.ndarray:
    """psi_dot = J_xpsi^+ x_dot (Eq. 3): the minimum-norm joint velocity.

    Exactly Eq. (3) while the smallest singular value of J_xpsi is at least
    ``SINGULAR_SIGMA``; below it, damped least squares whose damping grows smoothly
    to ``DLS_DAMPING`` at the singularity, so joint velocities stay bounded. At the
    straight arm (psi = 0) a request along Z then gives no motion instead of an
    infinite one.
    """
    out = np.zeros(CONFIG_DIM)
    _inverse_apply(
        np.ascontiguousarray(jx, dtype=float), np.asarray(xdot, dtype=float), out, np.zeros(1)
    )
    return out


def rod_velocity(geometry: Geometry, psi: object, xdot: object) -> np.ndarray:
    """l_dot = J_lpsi J_xpsi^+ x_dot (Eq. 4), m/s, shape (6,)."""
    cfg = _config(psi)
    return rod_jacobian(geometry, cfg) @ min_norm_inverse(tip_jacobian(geometry, cfg), xdot)


def tip_position_batch(geometry: Geometry, psis: object) -> np.ndarray:
    """Tip positions for N configurations in one call, shape (N, 3)."""
    return _batch_fk(geometry, psis)[0]


def tip_jacobian_batch(geometry: Geometry, psis: object) -> np.ndarray:
    """J_xpsi for N configurations in one call, shape (N, 3, 4)."""
    return _batch_fk(geometry, psis)[1]


def rod_lengths_batch(geometry: Geometry, psis: object) -> np.ndarray:
    """Rod lengths for N configurations in one call, shape (N, 6)."""
    return _batch_rods(geometry, psis)[0]


def rod_jacobian_batch(geometry: Geometry, psis: object) -> np.ndarray:
    """J_lpsi for N configurations in one call, shape (N, 6, 4)."""
    return _batch_rods(geometry, psis)[1]


def _batch_fk(geometry: Geometry, psis: object) -> tuple[np.ndarray, np.ndarray]:
    arr = _configs(psis)
    tips = np.zeros((arr.shape[0], 3))
    jxs = np.zeros((arr.shape[0], 3, CONFIG_DIM))
    _tip_batch(arr, geometry.packed(), tips, jxs)
    return tips, jxs


def _batch_rods(geometry: Geometry, psis: object) -> tuple[np.ndarray, np.ndarray]:
    arr = _configs(psis)
    lengths = np.zeros((arr.shape[0], RODS))
    jacs = np.zeros((arr.shape[0], RODS, CONFIG_DIM))
    _rods_batch(arr, geometry.packed(), lengths, jacs)
    return lengths, jacs
