"""Time stepping of the arm's equations of motion under a held rod-force command.

Table 1's dampers on 50 g masses make the ODE stiff: the fastest pole is near
-2e4 1/s, so one explicit RK4 step per 1 ms control period diverges. The default
integrator is ROS2, the two-stage linearly implicit Rosenbrock-W method of Verwer,
Spee, Blom and Hundsdorfer (1999): L-stable, second order for any approximation W of
the Jacobian, one factorization per step. W here holds the frozen inertia M(psi_n)
and the linear spring and damper terms, which are what make the system stiff;
gravity, Coriolis and the configuration dependence of J_lpsi^T f are left to the
explicit part (a W-method keeps its order with them left out).

With the state y = [psi, psi_dot] and W = I - gamma h [[0, I], [-M^-1 K, -M^-1 D]],
each solve W k = r reduces to one 4x4 SPD system
(M + gamma h D + gamma^2 h^2 K) k_v = M r_v - gamma h K r_psi, k_psi = r_psi + gamma h k_v.

``rk4`` is the classical explicit method with many small substeps, kept as the
reference the tests compare ROS2 against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import plants as _p
from ._linalg import cholesky_solve
from .dynamics import _stiffness_damping, _terms

__all__ = ["INTEGRATORS", "ROS2", "RK4"]

ROS2 = 0
RK4 = 1
INTEGRATORS = {"ros2": ROS2, "rk4": RK4}

_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


class StepWork:
    """Scratch arrays for ``_advance`` (allocated once per simulator)."""

    def __init__(self, terms_args: tuple[np.ndarray, ...]) -> None:
        self.terms = terms_args
        self.forces = np.zeros(6)
        self.buf = np.zeros((12, 4))
        self.mat = np.zeros((3, 4, 4))


@njit(cache=True, inline="always")
def _rod_forces(u, p, forces):
    """Rod forces (N) from held voltages for the plant ``p``."""
    km = p[_p.P_FORCE_PER_VOLT]
    fmax = p[_p.P_FORCE_LIMIT]
    for j in range(6):
        f = km * u[j]
        forces[j] = min(fmax, max(-fmax, f))


@njit(cache=True, inline="always")
def _accel(psi, dpsi, g, d, forces, terms, acc, rhs, chol):
    """acc = psi_ddot; leaves M and bias of this state in terms[0], terms[1]."""
    _terms(psi, dpsi, g, d, terms)
    _accel_from_terms(forces, terms, acc, rhs, chol)


@njit(cache=True, inline="always")
def _accel_from_terms(forces, terms, acc, rhs, chol):
    """psi_ddot from already evaluated dynamics terms."""
    M, bias, jl = terms[0], terms[1], terms[3]
    for a in range(4):
        s = -bias[a]
        for j in range(6):
            s += jl[j, a] * forces[j]
        rhs[a] = s
    ok = cholesky_solve(M, rhs, chol, acc)
    if not ok:
        for a in range(4):
            acc[a] = math.nan


@njit(cache=True, inline="always")
def _ros2_step(state, g, d, forces, h, terms, buf, mat, fresh):
    """One ROS2 step of length h on state = [psi (4), psi_dot (4)] (in place).

    ``fresh`` says that ``terms`` already hold the dynamics at this state (the
    closed loop evaluates them for its measurement), saving one evaluation.
    """
    psi = state[0:4]
    vel = state[4:8]
    stiff, damp = buf[0], buf[1]
    _stiffness_damping(g, d, stiff, damp)
    acc1, k1p, k1v, rhs = buf[2], buf[3], buf[4], buf[5]
    if fresh:
        _accel_from_terms(forces, terms, acc1, buf[11], mat[2])
    else:
        _accel(psi, vel, g, d, forces, terms, acc1, buf[11], mat[2])
    M = terms[0]
    W = mat[0]
    gh = _GAMMA * h
    for a in range(4):
        for b in range(4):
            W[a, b] = M[a, b]
        W[a, a] += gh * damp[a] + gh * gh * stiff[a]
    # stage 1: r = [vel, acc1]; M r_v = M acc1
    for a in range(4):
        s = 0.0
        for b in range(4):
            s += M[a, b] * acc1[b]
        rhs[a] = s - gh * stiff[a] * vel[a]
    cholesky_solve(W, rhs, mat[2], k1v)
    for a in range(4):
        k1p[a] = vel[a] + gh * k1v[a]
    # keep M_n for stage 2
    Mn = mat[1]
    for a in range(4):
        for b in range(4):
            Mn[a, b] = M[a, b]
    psi2, vel2, acc2 = buf[6], buf[7], buf[8]
    for a in range(4):
        psi2[a] = psi[a] + h * k1p[a]
        vel2[a] = vel[a] + h * k1v[a]
    _accel(psi2, vel2, g, d, forces, terms, acc2, buf[11], mat[2])
    # stage 2: r = F(y2) - 2 k1
    r2p, k2v = buf[9], buf[10]
    for a in range(4):
        r2p[a] = vel2[a] - 2.0 * k1p[a]
        acc2[a] = acc2[a] - 2.0 * k1v[a]
    for a in range(4):
        s = 0.0
        for b in range(4):
            s += Mn[a, b] * acc2[b]
        rhs[a] = s - gh * stiff[a] * r2p[a]
    cholesky_solve(W, rhs, mat[2], k2v)
    for a in range(4):
        k2p = r2p[a] + gh * k2v[a]
        psi[a] += h * (1.5 * k1p[a] + 0.5 * k2p)
        vel[a] += h * (1.5 * k1v[a] + 0.5 * k2v[a])


@njit(cache=True)
def _rk4_step(state, g, d, forces, h, terms, buf, mat):
    """One classical RK4 step of length h (reference only: needs h << 1e-4 s)."""
    y0p, y0v = buf[0], buf[1]
    for a in range(4):
        y0p[a] = state[a]
        y0v[a] = state[4 + a]
    kp_sum, kv_sum = buf[2], buf[3]
    tp, tv, acc = buf[4], buf[5], buf[6]
    for a in range(4):
        kp_sum[a] = 0.0
        kv_sum[a] = 0.0
        tp[a] = y0p[a]
        tv[a] = y0v[a]
    weights = (1.0, 2.0, 2.0, 1.0)
    nexts = (0.5, 0.5, 1.0, 0.0)
    for s in range(4):
        _accel(tp, tv, g, d, forces, terms, acc, buf[7], mat[2])
        w = weights[s]
        c = nexts[s]
        for a in range(4):
            kp_sum[a] += w * tv[a]
            kv_sum[a] += w * acc[a]
        for a in range(4):
            new_p = y0p[a] + c * h * tv[a]
            new_v = y0v[a] + c * h * acc[a]
            tp[a] = new_p
            tv[a] = new_v
    for a in range(4):
        state[a] = y0p[a] + h / 6.0 * kp_sum[a]
        state[4 + a] = y0v[a] + h / 6.0 * kv_sum[a]


@njit(cache=True, inline="always")
def _advance(state, u, g, d, p, dt, substeps, method, terms, forces, buf, mat, fresh):
    """Advance the plant by one control period dt with the voltages u held.

    ``fresh``: ``terms`` already hold the dynamics at the current state.
    """
    _rod_forces(u, p, forces)
    h = dt / substeps
    for i in range(substeps):
        if method == ROS2:
            _ros2_step(state, g, d, forces, h, terms, buf, mat, fresh and i == 0)
        else:
            _rk4_step(state, g, d, forces, h, terms, buf, mat)
