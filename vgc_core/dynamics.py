"""Lagrangian lumped-mass dynamics of the arm (paper Sec. 2.2 and Appendix, Eq. 5-7).

Each platform is a point mass ``m_i`` at its disk centre with a torsion spring and a
torsion damper on each of its two Euler angles; the gripper is a point mass ``m_t``
at the tip. Because every platform of a module shares that module's angles, the
spring energy summed over the platforms (Eq. 15) gives a generalized stiffness n k on
(alpha_i, beta_i) (n platforms per module). The damping follows Eq. 16 and the C
matrix of Eq. 19, which add c_x, c_y once per generalized coordinate: D = diag(c_x,
c_y, c_x, c_y) by default (``ArmDynamics.damping_per = "coordinate"``); the reading
with one damper per platform like the springs, D = n diag(...), is the option
``"platform"``. With rod forces ``f`` entering by virtual work, T = J_lpsi^T f, the
equations of motion are

    M(psi) psi_ddot + C(psi, psi_dot) psi_dot + X(psi) + D psi_dot = J_lpsi^T f    (Eq. 7)

with M = sum_k m_k J_k^T J_k (J_k = dP_k/dpsi), the velocity-product term
C psi_dot = sum_k m_k J_k^T (J_dot_k psi_dot), and X the gravity and spring forces.
The paper's Eq. 13 keeps only the x and z velocities of each mass; here all three
are kept (the arm moves in 3-D on the circle).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from . import geometry as _g
from .errors import InvalidParameter
from .geometry import CONFIG_DIM, RODS, Geometry
from .kinematics import ChainWork, _chain, _chain_scratch, _rods

__all__ = [
    "ArmDynamics",
    "DAMPING_PER",
    "DynamicsTerms",
    "dynamics_terms",
    "mechanical_energy",
    "static_rod_forces",
    "static_equilibrium",
]

# Layout of the packed float array of ArmDynamics.
D_MASS = 0
D_TIP_MASS = 1
D_KX = 2
D_KY = 3
D_CX = 4
D_CY = 5
D_GRAVITY = 6
D_DAMP_PER_PLATFORM = 7  # 1.0: damping n c (one damper per platform), 0.0: c (Eq. 16)
D_SIZE = 8

DAMPING_PER = ("coordinate", "platform")
"""The readings of Table 1's dampers ``ArmDynamics.damping_per`` accepts."""


@dataclass(frozen=True)
class ArmDynamics:
    """Parameters of the lumped-mass model; defaults are the paper's Table 1."""

    platform_mass_kg: float = 0.05
    """Mass of each equivalent mass point m_i (one per platform), kg."""
    tip_mass_kg: float = 0.06
    """Mass of the gripper m_t, at the tip, kg."""
    spring_x_nm_per_rad: float = 4.0
    """Torsion spring k_x about the X direction (alpha), per platform, N m/rad."""
    spring_y_nm_per_rad: float = 3.8
    """Torsion spring k_y about the Y direction (beta), per platform, N m/rad."""
    damping_x_nms_per_rad: float = 25.0
    """Torsion damper c_x about X (alpha), N m s/rad: per coordinate or per platform as
    ``damping_per`` says."""
    damping_y_nms_per_rad: float = 20.0
    """Torsion damper c_y about Y (beta), N m s/rad (see ``damping_per``)."""
    gravity_m_per_s2: float = 9.81
    """Gravitational acceleration along -Z, m/s^2 (0 switches gravity off)."""
    damping_scale: float = 1.0
    """Factor on both dampers (1 = Table 1). Table 1's dampers make the arm heavily
    overdamped (c / (n k) ~ 2 s per coordinate, ~6 s per platform); the reproduction
    study asks what happens with a lightly damped arm (docs/model.md)."""
    damping_per: str = "coordinate"
    """Where Table 1's dampers act. ``"coordinate"`` (default, the paper's Eq. 16 and
    the C matrix of Eq. 19): c_x, c_y once on each generalized coordinate, D =
    diag(c_x, c_y, c_x, c_y). ``"platform"``: one damper per platform like the springs
    of Eq. 15, so D = n diag(c_x, c_y, c_x, c_y) -- this model's reading before it
    followed Eq. 16, kept to measure what the choice changes (docs/model.md)."""

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name == "damping_per":
                continue
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise InvalidParameter(name, value, "a finite number >= 0")
        if self.platform_mass_kg <= 0:
            raise InvalidParameter("platform_mass_kg", self.platform_mass_kg, "a mass > 0 kg")
        if self.damping_per not in DAMPING_PER:
            raise InvalidParameter("damping_per", self.damping_per, " or ".join(DAMPING_PER))

    def damping_factor(self, platforms_per_module: int) -> int:
        """The generalized damping on each angle over Table 1's c: n per platform, else 1."""
        return platforms_per_module if self.damping_per == "platform" else 1

    def packed(self) -> np.ndarray:
        """The parameters as the flat float64 array the compiled kernels take."""
        d = np.zeros(D_SIZE)
        d[D_MASS] = self.platform_mass_kg
        d[D_TIP_MASS] = self.tip_mass_kg
        d[D_KX] = self.spring_x_nm_per_rad
        d[D_KY] = self.spring_y_nm_per_rad
        d[D_CX] = self.damping_x_nms_per_rad * self.damping_scale
        d[D_CY] = self.damping_y_nms_per_rad * self.damping_scale
        d[D_GRAVITY] = self.gravity_m_per_s2
        d[D_DAMP_PER_PLATFORM] = 1.0 if self.damping_per == "platform" else 0.0
        return d

    def to_dict(self) -> dict[str, object]:
        """Plain JSON-ready dictionary (recordings' metadata: every field, with units in
        its name, and ``damping_per``)."""
        return asdict(self)


# --------------------------------------------------------------------------- kernels


@njit(cache=True, inline="always")
def _damping_factor(g, d):
    """Generalized damping over c: n with a damper per platform, 1 per coordinate."""
    return g[_g.G_PLATFORMS] if d[D_DAMP_PER_PLATFORM] != 0.0 else 1.0


@njit(cache=True, inline="always")
def _stiffness_damping(g, d, stiff, damp):
    """Diagonal generalized stiffness n k (Eq. 15) and damping c or n c on psi (4 each)."""
    n = g[_g.G_PLATFORMS]
    nc = _damping_factor(g, d)
    for mod in range(2):
        stiff[2 * mod] = n * d[D_KX]
        stiff[2 * mod + 1] = n * d[D_KY]
        damp[2 * mod] = nc * d[D_CX]
        damp[2 * mod + 1] = nc * d[D_CY]


@njit(cache=True)
def _terms(psi, dpsi, g, d, terms):
    """Everything the integrator and the controllers need at one state.

    M (4x4); bias (4) = C psi_dot + X(psi) + D psi_dot, so that
    M psi_ddot = J_lpsi^T f - bias; rod lengths and J_lpsi; tip position and J_xpsi.
    ``terms`` is ``TermsWork.args()``: those outputs, then the chain's scratch.
    """
    M, bias, rod_len, rod_jac, tip, tip_jac = (
        terms[0],
        terms[1],
        terms[2],
        terms[3],
        terms[4],
        terms[5],
    )
    ch_R, ch_P, ch_dP, ch_aP = terms[6], terms[7], terms[8], terms[9]
    ch_dR, ch_Rd, ch_Rdd, ch_q = terms[10], terms[11], terms[12], terms[13]
    _chain(psi, dpsi, g, True, ch_R, ch_P, ch_dP, ch_aP, ch_dR, ch_Rd, ch_Rdd, ch_q)
    _rods(psi, g, rod_len, rod_jac)
    n_masses = ch_P.shape[0] - 1  # disks 1..2n and the tip (index 0 is the base)
    grav = d[D_GRAVITY]
    for a in range(4):
        bias[a] = 0.0
        for b in range(4):
            M[a, b] = 0.0
    for k in range(1, n_masses + 1):
        m = d[D_TIP_MASS] if k == n_masses else d[D_MASS]
        if m == 0.0:
            continue
        for a in range(4):
            s = 0.0
            for i in range(3):
                s += ch_dP[k, i, a] * ch_aP[k, i]
            bias[a] += m * (s + grav * ch_dP[k, 2, a])
            for b in range(a, 4):
                s = 0.0
                for i in range(3):
                    s += ch_dP[k, i, a] * ch_dP[k, i, b]
                M[a, b] += m * s
    for a in range(4):
        for b in range(a):
            M[a, b] = M[b, a]
    nplat = g[_g.G_PLATFORMS]
    nc = _damping_factor(g, d)
    for mod in range(2):
        bias[2 * mod] += nplat * d[D_KX] * psi[2 * mod] + nc * d[D_CX] * dpsi[2 * mod]
        bias[2 * mod + 1] += nplat * d[D_KY] * psi[2 * mod + 1] + nc * d[D_CY] * dpsi[2 * mod + 1]
    t = n_masses
    for i in range(3):
        tip[i] = ch_P[t, i]
        for c in range(4):
            tip_jac[i, c] = ch_dP[t, i, c]


@njit(cache=True)
def _terms_scratch(n):
    """Fresh output and scratch arrays of ``_terms`` (the ``terms`` tuple)."""
    outputs = (np.zeros((4, 4)), np.zeros(4), np.zeros(6), np.zeros((6, 4)), np.zeros(3),
               np.zeros((3, 4)))  # fmt: skip
    return outputs + _chain_scratch(n)


class TermsWork:
    """Output and scratch arrays of ``_terms`` for one geometry."""

    def __init__(self, n: int) -> None:
        self._args = _terms_scratch(n)
        self.M, self.bias, self.rod_len, self.rod_jac, self.tip, self.tip_jac = self._args[:6]

    def args(self) -> tuple[np.ndarray, ...]:
        return self._args


# ------------------------------------------------------------------- public wrappers


@dataclass(frozen=True)
class DynamicsTerms:
    """The terms of Eq. (7) at one state: M psi_ddot + bias = J_lpsi^T f."""

    mass_matrix: np.ndarray
    """M(psi), kg m^2 (4x4, symmetric positive definite)."""
    bias: np.ndarray
    """C(psi, psi_dot) psi_dot + X(psi) + D psi_dot, N m (4)."""
    gravity_spring: np.ndarray
    """X(psi): gravity and spring torques alone, N m (4)."""
    rod_jacobian: np.ndarray
    """J_lpsi, m/rad (6x4): rod forces f give torques J_lpsi^T f."""


def dynamics_terms(
    geometry: Geometry, dynamics: ArmDynamics, psi: object, psi_dot: object
) -> DynamicsTerms:
    """M, C psi_dot + X + D psi_dot, X and J_lpsi at one state (psi, psi_dot)."""
    cfg = np.asarray(psi, dtype=float).reshape(CONFIG_DIM)
    vel = np.asarray(psi_dot, dtype=float).reshape(CONFIG_DIM)
    work = TermsWork(geometry.platforms_per_module)
    g, d = geometry.packed(), dynamics.packed()
    _terms(cfg, vel, g, d, work.args())
    full = TermsWork(geometry.platforms_per_module)
    _terms(cfg, np.zeros(CONFIG_DIM), g, d, full.args())
    return DynamicsTerms(
        mass_matrix=work.M.copy(),
        bias=work.bias.copy(),
        gravity_spring=full.bias.copy(),
        rod_jacobian=work.rod_jac.copy(),
    )


def mechanical_energy(
    geometry: Geometry, dynamics: ArmDynamics, psi: object, psi_dot: object
) -> float:
    """Kinetic + gravitational + spring energy (J) of the arm at (psi, psi_dot)."""
    cfg = np.asarray(psi, dtype=float).reshape(CONFIG_DIM)
    vel = np.asarray(psi_dot, dtype=float).reshape(CONFIG_DIM)
    terms = dynamics_terms(geometry, dynamics, cfg, vel)
    kinetic = 0.5 * vel @ terms.mass_matrix @ vel
    work = ChainWork(geometry.platforms_per_module)
    _chain(cfg, vel, geometry.packed(), False, work.R, work.P, work.dP, work.aP,
           work.dR, work.Rd, work.Rdd, work.q)  # fmt: skip
    masses = np.full(work.P.shape[0], dynamics.platform_mass_kg)
    masses[0] = 0.0  # the base disk does not move
    masses[-1] = dynamics.tip_mass_kg
    gravity = dynamics.gravity_m_per_s2 * float(masses @ work.P[:, 2])
    n = geometry.platforms_per_module
    k = np.array([dynamics.spring_x_nm_per_rad, dynamics.spring_y_nm_per_rad] * 2)
    spring = 0.5 * n * float(k @ cfg**2)
    return float(kinetic + gravity + spring)


def static_rod_forces(geometry: Geometry, dynamics: ArmDynamics, psi: object) -> np.ndarray:
    """Minimum-norm rod forces f (N, 6) that hold the arm still at ``psi``.

    Solves J_lpsi^T f = X(psi) (gravity and springs) for the f of least norm; the two
    remaining degrees of freedom (equal pull on a module's rods) are left at zero.
    """
    terms = dynamics_terms(geometry, dynamics, psi, np.zeros(CONFIG_DIM))
    jl = terms.rod_jacobian
    return jl @ np.linalg.solve(jl.T @ jl, terms.gravity_spring)


def static_equilibrium(
    geometry: Geometry,
    dynamics: ArmDynamics,
    rod_forces: object,
    start: object | None = None,
    tol: float = 1e-12,
) -> np.ndarray:
    """The configuration where constant rod forces balance gravity and springs.

    Newton's method on X(psi) - J_lpsi(psi)^T f = 0 with a finite-difference Jacobian
    (this is a reference for tests and analysis, not a hot path).
    """
    f = np.asarray(rod_forces, dtype=float).reshape(RODS)
    psi = np.zeros(CONFIG_DIM) if start is None else np.asarray(start, dtype=float).copy()
    zero = np.zeros(CONFIG_DIM)

    def residual(p: np.ndarray) -> np.ndarray:
        t = dynamics_terms(geometry, dynamics, p, zero)
        return t.gravity_spring - t.rod_jacobian.T @ f

    for _ in range(50):
        r = residual(psi)
        if np.max(np.abs(r)) < tol:
            return psi
        jac = np.zeros((CONFIG_DIM, CONFIG_DIM))
        for c in range(CONFIG_DIM):
            e = np.zeros(CONFIG_DIM)
            e[c] = 1e-7
            jac[:, c] = (residual(psi + e) - residual(psi - e)) / 2e-7
        psi = psi - np.linalg.solve(jac, r)
    raise RuntimeError(f"static equilibrium did not converge (residual {np.max(np.abs(r)):.3g})")
