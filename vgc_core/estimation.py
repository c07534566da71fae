"""The arm's configuration from measured rod lengths, and the servo step of a measured robot.

A real robot measures six rod lengths (encoders) and, at a lower rate, the tip (a
tracker); it does not measure psi. The servo law needs J_lpsi and J_xpsi at the present
configuration (|Lambda| of Eq. 8, and the task-space error mapping), so the host
estimates psi by Gauss-Newton on l(psi) = l_measured, warm-started from the previous
step's estimate (the arm moves little in one control period, so two or three
iterations converge to encoder resolution). Six rods over-determine four angles; the
residual is the encoders' quantisation and any model error.

``_measured_step`` is the hardware twin of the simulator's closed-loop step: estimate,
Jacobians, then the one compiled ``controllers._control_law``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._linalg import cholesky_solve
from .controllers import _control_law
from .geometry import Geometry
from .kinematics import _chain_scratch, _fk_point, _rods

__all__ = ["estimate_config", "MeasuredStepWork", "GN_ITERATIONS"]

GN_ITERATIONS = 3


@njit(cache=True)
def _estimate_config(rods_meas, psi, g, length, jac, jtj, jtr, work, step, iterations):
    """Refine ``psi`` (in place) so that l(psi) matches ``rods_meas``; returns the RMS
    rod residual (m). A singular normal matrix leaves psi where it is."""
    for _ in range(iterations):
        _rods(psi, g, length, jac)
        for a in range(4):
            jtr[a] = 0.0
            for b in range(4):
                s = 0.0
                for j in range(6):
                    s += jac[j, a] * jac[j, b]
                jtj[a, b] = s + (1e-12 if a == b else 0.0)
            for j in range(6):
                jtr[a] += jac[j, a] * (length[j] - rods_meas[j])
        if not cholesky_solve(jtj, jtr, work, step):
            break
        for a in range(4):
            psi[a] -= step[a]
    _rods(psi, g, length, jac)
    s = 0.0
    for j in range(6):
        s += (length[j] - rods_meas[j]) ** 2
    return np.sqrt(s / 6.0)


@njit(cache=True)
def _measured_step(c, dt, rods_meas, tip_meas, tip_valid, psi, g, rods_des, tip_des, direction,
                   integral, prev_error, flags, u_out, lam_out, tip_out, length, rod_jac,
                   tip_jac, jtj, jtr, work, step, err_buf, P, dP, aP, R, dR, Rd, Rdd, q):  # fmt: skip
    """One servo step from measurements. Returns (|Lambda|, kp, kd); writes u (6),
    Lambda (3), the tip used (3: the tracker's when valid, else the model's at the
    estimated psi) and updates psi."""
    _estimate_config(rods_meas, psi, g, length, rod_jac, jtj, jtr, work, step, 3)
    _fk_point(psi, g, tip_out, tip_jac, P, dP, aP, R, dR, Rd, Rdd, q)
    if tip_valid:
        for i in range(3):
            tip_out[i] = tip_meas[i]
    return _control_law(c, dt, rods_meas, tip_out, rod_jac, tip_jac, rods_des, tip_des,
                        direction, integral, prev_error, flags, u_out, lam_out, err_buf)  # fmt: skip


class MeasuredStepWork:
    """Scratch for ``_measured_step`` (allocated once per backend)."""

    def __init__(self, geometry: Geometry) -> None:
        self.g = geometry.packed()
        self.length = np.zeros(6)
        self.rod_jac = np.zeros((6, 4))
        self.tip_jac = np.zeros((3, 4))
        self.jtj = np.zeros((4, 4))
        self.jtr = np.zeros(4)
        self.work = np.zeros((4, 4))
        self.step = np.zeros(4)
        self.err_buf = np.zeros(16)
        self.u = np.zeros(6)
        self.lam = np.zeros(3)
        self.tip = np.zeros(3)
        R, P, dP, aP, dR, Rd, Rdd, q = _chain_scratch(geometry.platforms_per_module)
        self.chain = (P, dP, aP, R, dR, Rd, Rdd, q)

    def step_args(self) -> tuple:
        return (self.u, self.lam, self.tip, self.length, self.rod_jac, self.tip_jac, self.jtj,
                self.jtr, self.work, self.step, self.err_buf, *self.chain)  # fmt: skip


def estimate_config(
    geometry: Geometry, rods_m: object, guess: object = (0.0, 0.0, 0.0, 0.0),
    iterations: int = 20,
) -> tuple[np.ndarray, float]:  # fmt: skip
    """(psi, RMS rod residual in m) that best explains six measured rod lengths."""
    rods = np.asarray(rods_m, dtype=float).reshape(6)
    psi = np.array(guess, dtype=float).reshape(4)
    w = MeasuredStepWork(geometry)
    residual = _estimate_config(rods, psi, w.g, w.length, w.rod_jac, w.jtj, w.jtr, w.work,
                                w.step, iterations)  # fmt: skip
    return psi, float(residual)
