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

``exponential`` solves the step's linearisation exactly: over one step the inertia
M(psi_n), gravity, the velocity products and the rod-force torques are held at the
step's start (they change little in a millisecond), which leaves the linear system
M psi_ddot + D psi_dot + K psi = F with constant F. Its velocity relaxes towards the
quasi-static D^-1 (F - K psi) through exp(-M^-1 D t): the slowest of those modes has a
time constant of about a quarter of a millisecond, comparable to the control period,
which one ROS2 step does not resolve (R(-4) = 0.17 where exp(-4) = 0.018). The
springs, K/D ~ 1 1/s against D/M ~ 4000 1/s, enter as a force changing linearly over
the step (-K vbar t, vbar from a first pass without them). One evaluation of the dynamics terms (the closed loop's
measurement already made it) and one 4x4 matrix exponential per step.
docs/model.md gives its agreement with RK4 at small steps, and ROS2's disagreement.

``rk4`` is the classical explicit method with many small substeps, kept as the
reference the tests compare ROS2 against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import plants as _p
from ._linalg import cholesky_back, cholesky_factor, cholesky_solve, expm4
from .dynamics import D_CX, D_CY, _damping_factor, _stiffness_damping, _terms

__all__ = ["INTEGRATORS", "ROS2", "RK4", "EXPONENTIAL"]

ROS2 = 0
RK4 = 1
EXPONENTIAL = 2
INTEGRATORS = {"ros2": ROS2, "rk4": RK4, "exponential": EXPONENTIAL}

_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
MAT_COUNT = 5
"""4x4 matrices of scratch ``mat``: W, M_n and a Cholesky factor (ROS2); -h M^-1 D,
its exponential, a factor and two products (exponential)."""
BUF_ROWS, BUF_COLS = 26, 24
"""Shape of the step scratch ``buf``: rows 0-11 the arm's ROS2/RK4 (4-vectors), rows
12-25 the two-mass drive's (20-state vectors and a flattened 6x4 J_lpsi)."""


class StepWork:
    """Scratch arrays for ``_advance`` (allocated once per simulator)."""

    def __init__(self, terms_args: tuple[np.ndarray, ...]) -> None:
        self.terms = terms_args
        self.forces = np.zeros(6)
        self.buf = np.zeros((BUF_ROWS, BUF_COLS))
        self.mat = np.zeros((MAT_COUNT, 4, 4))


@njit(cache=True, inline="always")
def _disturbance(p, t, j):
    """Rod-side disturbance force on rod j at time t (s), N: A sin(2 pi f t + phi_j)."""
    a = p[_p.P_DIST_AMPLITUDE]
    if a == 0.0:
        return 0.0
    return a * math.sin(2.0 * math.pi * p[_p.P_DIST_FREQUENCY] * t + p[_p.P_DIST_PHASE + j])


@njit(cache=True, inline="always")
def _motor_forces(u, p, forces):
    """Saturated motor forces clip(K_m u, +-f_max) (N) from held voltages."""
    km = p[_p.P_FORCE_PER_VOLT]
    fmax = p[_p.P_FORCE_LIMIT]
    for j in range(6):
        f = km * u[j]
        forces[j] = min(fmax, max(-fmax, f))


@njit(cache=True, inline="always")
def _rod_forces(u, p, forces, t):
    """DirectDrive: rod forces (N) = motor force + the rod-side disturbance at t."""
    _motor_forces(u, p, forces)
    for j in range(6):
        forces[j] += _disturbance(p, t, j)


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


@njit(cache=True, inline="always")
def _exponential_step(state, g, d, forces, h, terms, buf, mat, fresh):
    """One step of length h on state = [psi, psi_dot] by the exact solution of the step's
    linearisation (see the module's docstring), in place. ``fresh`` as for ROS2."""
    psi = state[0:4]
    vel = state[4:8]
    stiff, damp = buf[0], buf[1]
    _stiffness_damping(g, d, stiff, damp)
    if not fresh:
        _terms(psi, vel, g, d, terms)
    M, bias, jl = terms[0], terms[1], terms[3]
    B, E, chol = mat[0], mat[1], mat[2]
    g0, dv, w, col, unit = buf[2], buf[3], buf[4], buf[5], buf[6]
    if not cholesky_factor(M, chol):
        for a in range(8):
            state[a] = math.nan
        return
    for j in range(4):
        for a in range(4):
            unit[a] = 0.0
        unit[j] = -h * damp[j]
        cholesky_back(chol, unit, col)
        for a in range(4):
            B[a, j] = col[a]
    expm4(B, E, mat[3], mat[4])
    # G0 = F - K psi_n = J^T f - bias_n + D v_n
    for a in range(4):
        s = damp[a] * vel[a] - bias[a]
        for j in range(6):
            s += jl[j, a] * forces[j]
        g0[a] = s
    # Pass 0 without the springs' change over the step, for the mean velocity vbar;
    # pass 1 with the springs' force taken as -K vbar t, whose particular solution is
    # v_p(t) = D^-1 (G0 + M D^-1 K vbar) - D^-1 K vbar t.
    q, a0 = buf[7], buf[8]
    for a in range(4):
        q[a] = 0.0
    for sweep in range(2):
        for a in range(4):
            s = 0.0
            for b in range(4):
                s += M[a, b] * q[b]
            a0[a] = (g0[a] + s) / damp[a]
            dv[a] = vel[a] - a0[a]
        for a in range(4):
            s = dv[a]
            for b in range(4):
                s -= E[a, b] * dv[b]
            w[a] = s
        for a in range(4):
            s = 0.0
            for b in range(4):
                s += M[a, b] * w[b]
            col[a] = h * a0[a] - 0.5 * h * h * q[a] + s / damp[a]
        if sweep == 0:
            for a in range(4):
                q[a] = stiff[a] * col[a] / (h * damp[a])
    for a in range(4):
        s = a0[a] - h * q[a]
        for b in range(4):
            s += E[a, b] * dv[b]
        unit[a] = s
    for a in range(4):
        psi[a] += col[a]
        vel[a] = unit[a]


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
def _damped(g, d):
    """Every coordinate has a damper (the exponential step divides by them; an undamped
    arm, damping_scale 0, steps with ROS2)."""
    return _damping_factor(g, d) * min(d[D_CX], d[D_CY]) > 0.0


@njit(cache=True)
def _advance(state, u, g, d, p, dt, t, substeps, method, terms, forces, buf, mat, fresh):
    """Advance the plant by one control period dt from time t with the voltages u held.

    ``state`` is [psi, psi_dot] (8) for DirectDrive and [psi, psi_dot, y, y_dot] (20)
    for TwoMassDrive. ``fresh``: ``terms`` already hold the dynamics at this state.
    """
    h = dt / substeps
    if p[_p.P_KIND] == _p.KIND_TWO_MASS:
        _motor_forces(u, p, forces)
        for i in range(substeps):
            _two_mass_step(state, forces, g, d, p, h, t + i * h, method, terms, buf, mat)
        return
    for i in range(substeps):
        _rod_forces(u, p, forces, t + i * h)
        if method == EXPONENTIAL and _damped(g, d):
            _exponential_step(state, g, d, forces, h, terms, buf, mat, fresh and i == 0)
        elif method != RK4:
            _ros2_step(state, g, d, forces, h, terms, buf, mat, fresh and i == 0)
        else:
            _rk4_step(state, g, d, forces, h, terms, buf, mat)


# ------------------------------------------------------------------ two-mass drive
#
# State [psi (4), psi_dot (4), y (6), y_dot (6)]. Rows of ``buf`` (26 x 24) 12..25 are
# this plant's scratch. The W of ROS2 holds, besides the arm's inertia, springs and
# dampers, the linear rod-spring and motor terms frozen at the step's start:
#
#   A = [[0, I, 0, 0], [-M^-1 (K + k J^T J), -M^-1 D, k M^-1 J^T, 0],
#        [0, 0, 0, I], [k J / m, 0, -k I / m, -b I / m]]
#
# With g = gamma h, (I - g A) z = r reduces, eliminating z_psi = r_psi + g z_v,
# z_y = r_y + g z_w and then each rod's z_w, to one 4x4 SPD system
#   (M + g D + g^2 (K + k J^T J) - sum_j c^2/e J_j^T J_j) z_v = R1 + sum_j c/e J_j^T R2_j
# with c = g^2 k, e = m + g b + g^2 k, R1 = M r_v - g (K r_psi + k J^T J r_psi)
# + g k J^T r_y, R2_j = m r_w + g k (J r_psi)_j - g k r_y; z_w = (R2 + c J z_v)/e.
# A stuck motor (friction holding it) has z_y = z_w = 0 and drops out of the sums.
# Friction (held constant over a step) and the backlash's dead zone stay explicit.


@njit(cache=True, inline="always")
def _dead_zone(x, half):
    if x > half:
        return x - half
    if x < -half:
        return x + half
    return 0.0


@njit(cache=True, inline="always")
def _arm_rows(state, t, p, g, d, terms, out, spring, arm_f, rhs, chol):
    """out[0:8] = [psi_dot, psi_ddot]; spring = rod forces k dz(y - l) (N)."""
    _terms(state[0:4], state[4:8], g, d, terms)
    rod_len = terms[2]
    k = p[_p.P_ROD_STIFFNESS]
    half = 0.5 * p[_p.P_BACKLASH]
    for j in range(6):
        f = k * _dead_zone(state[8 + j] - rod_len[j], half)
        spring[j] = f
        arm_f[j] = f + _disturbance(p, t, j)
    _accel_from_terms(arm_f, terms, out[4:8], rhs, chol)
    for a in range(4):
        out[a] = state[4 + a]


@njit(cache=True, inline="always")
def _motor_rows(state, motor_f, spring, fric, stuck, p, out):
    """out[8:20] = [y_dot, y_ddot]; zero for stuck motors."""
    m = p[_p.P_MOTOR_MASS]
    b = p[_p.P_MOTOR_DAMPING]
    for j in range(6):
        if stuck[j] != 0.0:
            out[8 + j] = 0.0
            out[14 + j] = 0.0
        else:
            w = state[14 + j]
            out[8 + j] = w
            out[14 + j] = (motor_f[j] - b * w - spring[j] - fric[j]) / m


@njit(cache=True, inline="always")
def _friction_state(state, motor_f, spring, p, fric, stuck):
    """Stick or slip for this step (Karnopp): a motor at rest sticks while the net
    force on it is within the breakaway force; otherwise Coulomb friction of size
    ``friction_n`` acts against its motion (or against the net force at breakaway).
    ``fric`` is the friction magnitude signed as the motion it opposes."""
    fc = p[_p.P_FRICTION]
    fs = p[_p.P_STICTION]
    for j in range(6):
        fric[j] = 0.0
        stuck[j] = 0.0
        if fc == 0.0:
            continue
        w = state[14 + j]
        if w == 0.0:
            net = motor_f[j] - spring[j]
            if abs(net) <= fs:
                stuck[j] = 1.0
            else:
                fric[j] = fc if net > 0.0 else -fc
        else:
            fric[j] = fc if w > 0.0 else -fc


@njit(cache=True, inline="always")
def _stop_reversals(state, fric, stuck):
    """Coulomb friction cannot reverse a motion: a slipping motor whose velocity
    crossed zero in the step stops there (the next step decides stick or slip)."""
    for j in range(6):
        if stuck[j] == 0.0 and fric[j] != 0.0 and state[14 + j] * fric[j] < 0.0:
            state[14 + j] = 0.0


@njit(cache=True, inline="always")
def _w_solve(r, z, gh, p, Mn, Jn, stiff, damp, stuck, Wr, chol, jr, r2, rhs, zv):
    """z = W^-1 r for the two-mass W (see the block comment above); Wr is the
    reduced 4x4 matrix built by ``_two_mass_w``."""
    k = p[_p.P_ROD_STIFFNESS]
    m = p[_p.P_MOTOR_MASS]
    b = p[_p.P_MOTOR_DAMPING]
    c = gh * gh * k
    e = m + gh * b + c
    for j in range(6):
        s = 0.0
        for a in range(4):
            s += Jn[j * 4 + a] * r[a]
        jr[j] = s
    for a in range(4):
        s = 0.0
        for bb in range(4):
            s += Mn[a, bb] * r[4 + bb]
        rhs[a] = s - gh * stiff[a] * r[a]
    for j in range(6):
        coef = -gh * k * jr[j] + gh * k * r[8 + j]
        if stuck[j] == 0.0:
            r2[j] = m * r[14 + j] + gh * k * jr[j] - gh * k * r[8 + j]
            coef += c / e * r2[j]
        else:
            r2[j] = 0.0
        for a in range(4):
            rhs[a] += coef * Jn[j * 4 + a]
    ok = cholesky_solve(Wr, rhs, chol, zv)
    if not ok:
        for a in range(4):
            zv[a] = math.nan
    for a in range(4):
        z[4 + a] = zv[a]
        z[a] = r[a] + gh * zv[a]
    for j in range(6):
        if stuck[j] != 0.0:
            z[8 + j] = 0.0
            z[14 + j] = 0.0
        else:
            s = 0.0
            for a in range(4):
                s += Jn[j * 4 + a] * zv[a]
            zw = (r2[j] + c * s) / e
            z[14 + j] = zw
            z[8 + j] = r[8 + j] + gh * zw


@njit(cache=True, inline="always")
def _two_mass_w(gh, p, M, jac, stiff, damp, stuck, Wr, Mn, Jn):
    """Build the reduced W (4x4) and keep M_n, J_n for both stages."""
    k = p[_p.P_ROD_STIFFNESS]
    c = gh * gh * k
    e = p[_p.P_MOTOR_MASS] + gh * p[_p.P_MOTOR_DAMPING] + c
    for a in range(4):
        for bb in range(4):
            Mn[a, bb] = M[a, bb]
            Wr[a, bb] = M[a, bb]
        Wr[a, a] += gh * damp[a] + gh * gh * stiff[a]
    for j in range(6):
        for a in range(4):
            Jn[j * 4 + a] = jac[j, a]
        w = c if stuck[j] != 0.0 else c - c * c / e
        for a in range(4):
            for bb in range(4):
                Wr[a, bb] += w * jac[j, a] * jac[j, bb]


@njit(cache=True)
def _two_mass_step(state, motor_f, g, d, p, h, t, method, terms, buf, mat):
    """One step of length h (ROS2 with the W above, or classical RK4) from time t."""
    spring, fric, stuck = buf[12][0:6], buf[12][6:12], buf[12][12:18]
    arm_f, jr, r2 = buf[13][0:6], buf[13][6:12], buf[13][12:18]
    rhs4, zv = buf[14][0:4], buf[14][4:8]
    Jn = buf[15]
    F1, k1, y2, F2, k2 = buf[16], buf[17], buf[18], buf[19], buf[20]
    rhs, chol = buf[11], mat[2]
    n = 20
    if method != RK4:
        stiff, damp = buf[0], buf[1]
        _stiffness_damping(g, d, stiff, damp)
        _arm_rows(state, t, p, g, d, terms, F1, spring, arm_f, rhs, chol)
        _friction_state(state, motor_f, spring, p, fric, stuck)
        _motor_rows(state, motor_f, spring, fric, stuck, p, F1)
        gh = _GAMMA * h
        Wr, Mn = mat[0], mat[1]
        _two_mass_w(gh, p, terms[0], terms[3], stiff, damp, stuck, Wr, Mn, Jn)
        _w_solve(F1, k1, gh, p, Mn, Jn, stiff, damp, stuck, Wr, chol, jr, r2, rhs4, zv)
        for i in range(n):
            y2[i] = state[i] + h * k1[i]
        _arm_rows(y2, t + h, p, g, d, terms, F2, spring, arm_f, rhs, chol)
        _motor_rows(y2, motor_f, spring, fric, stuck, p, F2)
        for i in range(n):
            F2[i] -= 2.0 * k1[i]
        _w_solve(F2, k2, gh, p, Mn, Jn, stiff, damp, stuck, Wr, chol, jr, r2, rhs4, zv)
        for i in range(n):
            state[i] += h * (1.5 * k1[i] + 0.5 * k2[i])
    else:
        y0, ksum, tmp, F = buf[21], buf[22], buf[23], buf[24]
        for i in range(n):
            y0[i] = state[i]
            ksum[i] = 0.0
            tmp[i] = state[i]
        _arm_rows(state, t, p, g, d, terms, F, spring, arm_f, rhs, chol)
        _friction_state(state, motor_f, spring, p, fric, stuck)
        weights = (1.0, 2.0, 2.0, 1.0)
        nexts = (0.5, 0.5, 1.0, 0.0)
        for s in range(4):
            if s > 0:
                _arm_rows(tmp, t + nexts[s - 1] * h, p, g, d, terms, F, spring, arm_f, rhs,
                          chol)  # fmt: skip
            _motor_rows(tmp, motor_f, spring, fric, stuck, p, F)
            for i in range(n):
                ksum[i] += weights[s] * F[i]
                tmp[i] = y0[i] + nexts[s] * h * F[i]
        for i in range(n):
            state[i] = y0[i] + h / 6.0 * ksum[i]
    _stop_reversals(state, fric, stuck)


# ------------------------------------------------------------------ measurements

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@njit(cache=True, inline="always")
def _mix64(z):
    """splitmix64's finaliser: a bijective hash of a 64-bit word."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, inline="always")
def _uniform(seed, k, lane):
    """A uniform number in (0, 1) that depends only on (seed, step k, lane).

    Counter-based rather than a generator's state, so a noisy run is the same
    whether it runs in one block or many, on any thread, alone or in a batch.
    """
    z = _mix64(np.uint64(seed) * _GOLDEN + np.uint64(k) * np.uint64(16) + np.uint64(lane))
    return (np.float64(z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def _gauss(seed, k, lane):
    """A standard normal number for (seed, k, lane) (Box-Muller on two lanes)."""
    u1 = _uniform(seed, k, 2 * lane)
    u2 = _uniform(seed, k, 2 * lane + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, inline="always")
def _measure(state, p, k, rod_len, tip, rods_meas, tip_meas):
    """What the servo sees at step k: the encoders' rod lengths and the tip.

    Encoders: the motor side y for the two-mass drive, l(psi) for the direct drive,
    rounded to a count when ``encoder_counts_per_m`` > 0. Tip: the true tip plus
    Gaussian noise of ``tip_noise_m`` (seeded by step, so deterministic).
    """
    two = p[_p.P_KIND] == _p.KIND_TWO_MASS
    cpm = p[_p.P_COUNTS_PER_M]
    for j in range(6):
        r = state[8 + j] if two else rod_len[j]
        if cpm > 0.0:
            r = math.floor(r * cpm + 0.5) / cpm
        rods_meas[j] = r
    sd = p[_p.P_TIP_NOISE]
    seed = int(p[_p.P_SEED])
    for a in range(3):
        tip_meas[a] = tip[a] + (sd * _gauss(seed, k, a) if sd > 0.0 else 0.0)
