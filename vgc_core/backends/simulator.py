"""The simulated robot: the arm's dynamics, a plant model and an integrator, in-process.

The plant (``DirectDrive``, the paper's; or ``TwoMassDrive``) sets the state's size
and what the servo measures; ``batch_scores`` (the tuner's) runs every plant.

A block of control steps runs in one compiled call (``_closed_loop``): measure the
state, run the servo law, integrate the plant over one control period with the
voltages held (zero-order hold, as a digital servo drives its motors). The servo law
is ``controllers._control_law`` - the same code a hardware backend calls - so there
is one implementation of the physics and one of the control law.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from ..controllers import C_KI, Controller, ServoState, _control_law
from ..dynamics import ArmDynamics, TermsWork, _terms, static_rod_forces
from ..errors import InvalidParameter
from ..fluctuation import _window_s
from ..geometry import Geometry
from ..integrators import (
    BUF_COLS,
    BUF_ROWS,
    INTEGRATORS,
    MAT_COUNT,
    StepWork,
    _advance,
    _measure,
)
from ..kinematics import rod_lengths
from ..planning import TrialPlan
from ..plants import P_FORCE_PER_VOLT, DirectDrive, Noise, Plant, TwoMassDrive
from .base import SampleBlock

__all__ = ["Simulator", "batch_scores"]


@njit(cache=True)
def _closed_loop(state, c, integral, prev_error, flags, g, d, p, method, substeps, dt,
                 rods_des, tip_des, direction, k0, n, terms, forces, buf, mat,
                 out_x, out_rods, out_u, out_cfg, out_lam, out_lnorm, out_kp, out_kd):  # fmt: skip
    """Run control steps k0 .. k0 + n - 1 of a plan from ``state`` (in place).

    The servo sees the plant's measurements (``_measure``: encoders, noisy tip); the
    recorded tip is the true one, the recorded rods the encoders' readings.
    """
    u = np.zeros(6)
    lam = np.zeros(3)
    err_buf = np.zeros(16)
    rods_meas = np.zeros(6)
    tip_meas = np.zeros(3)
    rod_len, rod_jac, tip, tip_jac = terms[2], terms[3], terms[4], terms[5]
    for i in range(n):
        k = k0 + i
        _terms(state[0:4], state[4:8], g, d, terms)
        _measure(state, p, k, rod_len, tip, rods_meas, tip_meas)
        lam_norm, kp, kd = _control_law(
            c, dt, rods_meas, tip_meas, rod_jac, tip_jac, rods_des[k], tip_des[k],
            direction[k], integral, prev_error, flags, u, lam, err_buf,
        )  # fmt: skip
        for a in range(3):
            out_x[i, a] = tip[a]
            out_lam[i, a] = lam[a]
        for j in range(6):
            out_rods[i, j] = rods_meas[j]
            out_u[i, j] = u[j]
        for a in range(4):
            out_cfg[i, a] = state[a]
        out_lnorm[i] = lam_norm
        out_kp[i] = kp
        out_kd[i] = kd
        _advance(state, u, g, d, p, dt, k * dt, substeps, method, terms, forces, buf, mat,
                 True)  # fmt: skip


@njit(cache=True, nogil=True)
def _batch(state0, cs, preload, g, d, p, method, substeps, dt, rods_des, tip_des, direction,
           stride, window, scores):  # fmt: skip
    """Run one whole trial per controller row of ``cs`` and score it.

    scores[b] = (mean S, RMS tracking error, max tracking error, final-state finite).
    Serial and ``nogil``: ``batch_scores`` runs one call per core on Python threads.
    Why not numba's ``prange`` (issue 16): a ``prange`` version of this loop scored VG
    wrongly, and the cause was found: scratch shared by the threads. ``rods_meas`` and
    ``tip_meas`` were allocated once outside the loop, and numba hoists the allocations
    of inlined code out of a ``prange`` loop, so the sensitivity's scratch near a
    singularity (the straight start) became shared as well. With both per row the
    ``prange`` version agrees; plain threads over calls with their own scratch cannot
    race at all, cost nothing measurable against it, and compile faster.
    """
    steps = rods_des.shape[0]
    B = cs.shape[0]
    fr = 2 * int(g[0]) + 1
    M, bias, rl, rj = np.zeros((B, 4, 4)), np.zeros((B, 4)), np.zeros((B, 6)), np.zeros((B, 6, 4))
    tp, tj = np.zeros((B, 3)), np.zeros((B, 3, 4))
    cR, cP, cdP, caP = (np.zeros((B, fr, 3, 3)), np.zeros((B, fr + 1, 3)),
                        np.zeros((B, fr + 1, 3, 4)), np.zeros((B, fr + 1, 3)))  # fmt: skip
    cdR, cRd, cRdd, cq = (np.zeros((B, fr, 4, 3, 3)), np.zeros((B, fr, 3, 3)),
                          np.zeros((B, fr, 3, 3)), np.zeros((B, 2, 8, 3, 3)))  # fmt: skip
    forces_all, mat_all = np.zeros((B, 6)), np.zeros((B, MAT_COUNT, 4, 4))
    buf_all = np.zeros((B, BUF_ROWS, BUF_COLS))
    n_state = state0.shape[0]
    states = np.zeros((B, n_state))
    rods_meas, tip_meas = np.zeros(6), np.zeros(3)
    integrals = np.zeros((B, 6))
    prev_all, flags_all = np.zeros((B, 6)), np.zeros((B, 1))
    u_all, lam_all, err_all = np.zeros((B, 6)), np.zeros((B, 3)), np.zeros((B, 16))
    rings = np.zeros((B, window, 3))
    for b in range(B):
        states[b] = state0
        integrals[b] = preload
    for b in range(B):
        terms = (M[b], bias[b], rl[b], rj[b], tp[b], tj[b], cR[b], cP[b], cdP[b], caP[b],
                 cdR[b], cRd[b], cRdd[b], cq[b])  # fmt: skip
        forces, buf, mat = forces_all[b], buf_all[b], mat_all[b]
        state, integral, prev_error, flags = states[b], integrals[b], prev_all[b], flags_all[b]
        u, lam, err_buf, ring = u_all[b], lam_all[b], err_all[b], rings[b]
        samples = 0
        s_sum = 0.0
        s_count = 0
        e2_sum = 0.0
        e_max = 0.0
        c = cs[b]
        for k in range(steps):
            _terms(state[0:4], state[4:8], g, d, terms)
            tip = terms[4]
            e2 = 0.0
            for a in range(3):
                ea = tip[a] - tip_des[k, a]
                e2 += ea * ea
            e2_sum += e2
            e_max = max(e_max, np.sqrt(e2))
            if k % stride == 0:
                for a in range(3):
                    ring[samples % window, a] = tip[a] - tip_des[k, a]
                samples += 1
                s = _window_s(ring, samples, window)
                if samples >= window:
                    s_sum += s
                    s_count += 1
            _measure(state, p, k, terms[2], tip, rods_meas, tip_meas)
            _control_law(c, dt, rods_meas, tip_meas, terms[3], terms[5], rods_des[k],
                         tip_des[k], direction[k], integral, prev_error, flags, u, lam,
                         err_buf)  # fmt: skip
            _advance(state, u, g, d, p, dt, k * dt, substeps, method, terms, forces, buf, mat,
                     True)  # fmt: skip
        scores[b, 0] = s_sum / s_count if s_count > 0 else np.nan
        scores[b, 1] = np.sqrt(e2_sum / steps)
        scores[b, 2] = e_max
        finite = 1.0
        for a in range(n_state):
            if not np.isfinite(state[a]):
                finite = 0.0
        scores[b, 3] = finite


class Simulator:
    """The default backend: the lumped-mass arm driven through a plant model."""

    name = "sim"

    def __init__(
        self,
        geometry: Geometry | None = None,
        dynamics: ArmDynamics | None = None,
        plant: Plant | None = None,
        integrator: str = "exponential",
        substeps: int = 1,
    ) -> None:
        if integrator not in INTEGRATORS:
            raise InvalidParameter("integrator", integrator, " or ".join(INTEGRATORS))
        if not isinstance(substeps, int) or not 1 <= substeps <= 10000:
            raise InvalidParameter("substeps", substeps, "an integer from 1 to 10000")
        self.geometry = geometry or Geometry()
        self.dynamics = dynamics or ArmDynamics()
        self.plant = plant or DirectDrive()
        self._own_plant = self.plant
        """The plant as built; ``use_noise`` puts a trial's noise on a copy of it."""
        self.integrator = integrator
        self.substeps = substeps
        self._g = self.geometry.packed()
        self._d = self.dynamics.packed()
        self._p = self.plant.packed()
        self._method = INTEGRATORS[integrator]
        self._terms = TermsWork(self.geometry.platforms_per_module)
        self._step = StepWork(self._terms.args())
        if not isinstance(self.plant, (DirectDrive, TwoMassDrive)):
            raise InvalidParameter("plant", self.plant, "DirectDrive or TwoMassDrive")
        self.state = np.zeros(8 + self.plant.extra_states)
        """[psi (rad, 4), psi_dot (rad/s, 4)] of the simulated arm, then the plant's own
        states: [y (m, 6), y_dot (m/s, 6)] of the motors for the two-mass drive."""
        self.time_s = 0.0
        """Time of ``advance`` since the last ``reset`` (drives the disturbance)."""
        self._zeroed = False

    # -- Backend interface -------------------------------------------------------
    def prepare(self, plan: TrialPlan) -> np.ndarray:
        self.reset(plan.start_config)
        return self.holding_voltages(plan.start_config)

    def run_block(
        self, controller: Controller, servo: ServoState, plan: TrialPlan, out: SampleBlock
    ) -> None:
        k0, n = out.first, len(out)
        w = self._step
        _closed_loop(
            self.state, controller.packed(), servo.integral, servo.prev_error, servo.flags,
            self._g, self._d, self._p, self._method, self.substeps, plan.dt,
            plan.rods_desired, plan.x_desired, plan.direction, k0, n, w.terms, w.forces,
            w.buf, w.mat, out.x_actual, out.rods_actual, out.voltage, out.config,
            out.lambda_vec, out.lambda_norm, out.kp, out.kd,
        )  # fmt: skip
        out.t[:] = plan.t[k0 : k0 + n]
        out.x_desired[:] = plan.x_desired[k0 : k0 + n]
        out.rods_desired[:] = plan.rods_desired[k0 : k0 + n]
        out.ki[:] = controller.packed()[C_KI]

    def zero_outputs(self) -> None:
        self._zeroed = True

    def describe(self) -> dict[str, object]:
        return {
            "backend": self.name,
            "geometry": self.geometry.to_dict(),
            "dynamics": self.dynamics.to_dict(),
            "plant": self.plant.to_dict(),
            "integrator": self.integrator,
            "substeps": self.substeps,
        }

    # -- simulator-only tools ----------------------------------------------------
    def use_noise(self, noise: Noise | None) -> None:
        """Run the next trials with ``noise`` in place of the plant's own
        non-idealities (None: the plant as built). The recording's ``plant`` says which."""
        self.plant = self._own_plant if noise is None else noise.applied_to(self._own_plant)
        self._p = self.plant.packed()

    def reset(self, config: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Put the arm at ``config`` (rad), at rest unless ``velocity`` is given.

        The two-mass drive's motors are put at rest where their springs carry the
        holding forces of ``config`` (``initial_state``), so that the holding
        voltages keep everything still.
        """
        self.state[:] = self.initial_state(config)
        if velocity is not None:
            self.state[4:8] = np.asarray(velocity, dtype=float)
        self.time_s = 0.0
        self._zeroed = False

    def encoder_lengths(self) -> np.ndarray:
        """Rod lengths (m) the rod encoders read now: the motor-side positions y with a
        drive that has them (``TwoMassDrive``: the encoder sits on the motor), the arm's
        own l(psi) otherwise. The virtual rig reports these, as a board would."""
        if self.plant.extra_states:
            return self.state[8:14].copy()
        return rod_lengths(self.geometry, self.state[:4])

    def initial_state(self, config: np.ndarray) -> np.ndarray:
        """The full state at rest at ``config``, motors (if any) holding it statically."""
        state = np.zeros(8 + self.plant.extra_states)
        state[:4] = np.asarray(config, dtype=float)
        if isinstance(self.plant, TwoMassDrive):
            forces = static_rod_forces(self.geometry, self.dynamics, state[:4])
            lengths = rod_lengths(self.geometry, state[:4])
            state[8:14] = lengths + self.plant.motor_offset(forces)
        return state

    def holding_voltages(self, config: np.ndarray) -> np.ndarray:
        """Voltages whose rod forces hold ``config`` still (minimum-norm forces)."""
        forces = static_rod_forces(self.geometry, self.dynamics, config)
        return forces / self._p[P_FORCE_PER_VOLT]

    def advance(self, voltages: np.ndarray, dt: float) -> None:
        """Integrate the plant for ``dt`` seconds with ``voltages`` held (open loop)."""
        w = self._step
        _advance(self.state, np.asarray(voltages, dtype=float), self._g, self._d, self._p, dt,
                 self.time_s, self.substeps, self._method, w.terms, w.forces, w.buf, w.mat,
                 False)  # fmt: skip
        self.time_s += dt


def batch_scores(
    simulator: Simulator,
    controllers: list[Controller],
    plan: TrialPlan,
    stride: int,
    window: int = 5,
    workers: int | None = None,
) -> np.ndarray:
    """Run the same plan once per controller, in parallel, and score each run.

    Returns an (N, 4) array: mean S (m^2), RMS and max tracking error (m), and 1.0
    where the run stayed finite (0.0 where it diverged). All controllers must share
    the servo settings' preload choice; the start and preload are the plan's.
    ``workers``: threads (default: one per core). Each runs its share of the rows in
    one serial compiled call with scratch of its own, so the scores do not depend on
    the count (tested for 1 to 3).
    """
    if not controllers:
        raise InvalidParameter("controllers", controllers, "at least one controller")
    cs = np.stack([c.packed() for c in controllers])
    preload = simulator.holding_voltages(plan.start_config)
    if not controllers[0].settings.preload_integral:
        preload = np.zeros(6)
    state0 = simulator.initial_state(plan.start_config)
    scores = np.zeros((len(controllers), 4))
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise InvalidParameter("workers", workers, "an integer >= 1")
    workers = max(1, min(workers or os.cpu_count() or 1, len(controllers)))
    chunks = np.array_split(np.arange(len(controllers)), workers)

    def run(idx: np.ndarray) -> None:
        part = np.zeros((idx.size, 4))
        _batch(state0, np.ascontiguousarray(cs[idx]), preload, simulator._g, simulator._d,
               simulator._p, simulator._method, simulator.substeps, plan.dt, plan.rods_desired,
               plan.x_desired, plan.direction, stride, window, part)  # fmt: skip
        scores[idx] = part

    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(run, [c for c in chunks if c.size]))
    return scores
