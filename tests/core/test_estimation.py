"""Configuration from measured rod lengths, and the measured servo step."""

from __future__ import annotations

import numpy as np
import pytest

from vgc_core import Geometry, rod_jacobian, rod_lengths, tip_jacobian, tip_position
from vgc_core.controllers import Controller, PIDGains, ServoState, VGGains, _control_law
from vgc_core.estimation import MeasuredStepWork, _measured_step, estimate_config

G = Geometry()
rng = np.random.default_rng(7)
CONFIGS = [rng.uniform(-0.6, 0.6, 4) for _ in range(20)] + [np.zeros(4)]


@pytest.mark.parametrize("psi", CONFIGS, ids=lambda p: np.array2string(p, precision=2))
def test_exact_rod_lengths_give_back_the_configuration(psi):
    est, residual = estimate_config(G, rod_lengths(G, psi))
    assert np.allclose(est, psi, atol=1e-10) and residual < 1e-12


def test_encoder_quantisation_moves_the_estimate_by_about_its_resolution():
    worst = 0.0
    for psi in CONFIGS:
        counts = np.rint(rod_lengths(G, psi) * 1e6)  # 1 um per count
        est, residual = estimate_config(G, counts / 1e6)
        assert residual < 1e-6  # within one count (RMS over six rods)
        worst = max(worst, float(np.abs(tip_position(G, est) - tip_position(G, psi)).max()))
    assert worst < 50e-6  # the tip within 50 um from 1 um encoders


@pytest.mark.parametrize("gains", [PIDGains(200, 25, 4), VGGains(13000, 23, 0.035)])
def test_the_measured_step_is_the_simulators_servo_law_at_the_true_state(gains):
    controller = Controller(gains)
    psi = np.array([0.1, -0.2, 0.3, 0.05])
    rods, tip = rod_lengths(G, psi), tip_position(G, psi)
    rods_des, tip_des = rods + 1e-3, tip + np.array([1e-3, 0, 0])
    direction = np.array([1.0, 0.0, 0.0])
    a, b = ServoState(np.full(6, 0.5)), ServoState(np.full(6, 0.5))
    u_ref, lam_ref = np.zeros(6), np.zeros(3)
    ref = _control_law(controller.packed(), 1e-3, rods, tip, rod_jacobian(G, psi),
                       tip_jacobian(G, psi), rods_des, tip_des, direction, a.integral,
                       a.prev_error, a.flags, u_ref, lam_ref, np.zeros(16))  # fmt: skip
    w = MeasuredStepWork(G)
    guess = psi + 0.01  # a step behind, as in a real loop
    got = _measured_step(
        controller.packed(), 1e-3, rods, tip, True, guess, w.g, rods_des, tip_des, direction,
        b.integral, b.prev_error, b.flags, *w.step_args(),
    )  # fmt: skip
    assert np.allclose(guess, psi, atol=1e-9)
    assert np.allclose(got, ref, rtol=1e-9) and np.allclose(w.u, u_ref, rtol=1e-9)
    assert np.allclose(w.lam, lam_ref, rtol=1e-9)
    assert np.allclose(b.integral, a.integral)


def test_without_a_valid_tracker_the_model_tip_is_used():
    psi = np.array([0.2, 0.1, -0.1, 0.0])
    w = MeasuredStepWork(G)
    s = ServoState()
    _measured_step(Controller(PIDGains(200, 25, 4)).packed(), 1e-3, rod_lengths(G, psi),
                   np.array([9.0, 9.0, 9.0]), False, np.zeros(4), w.g, rod_lengths(G, psi),
                   tip_position(G, psi), np.array([1.0, 0, 0]), s.integral, s.prev_error,
                   s.flags, *w.step_args())  # fmt: skip
    assert np.allclose(w.tip, tip_position(G, psi), atol=1e-9)
