"""The servo laws: Eq. 9 by hand, Eq. 10 with both clamps, limits and anti-windup."""

from __future__ import annotations

import numpy as np
import pytest

from vgc_core import (
    Controller,
    Geometry,
    InvalidParameter,
    PIDGains,
    ServoSettings,
    VGGains,
    rod_jacobian,
    rod_lengths,
    tip_jacobian,
    tip_position,
    velocity_sensitivity,
    vg_gains,
)
from vgc_core.controllers import C_LMAX, LAMBDA_MAX, LAMBDA_MIN, ServoState, _control_law

PSI = np.array([0.05, -0.12, 0.1, 0.2])
DT = 1e-3


def _step(controller: Controller, state: ServoState, rods_meas, rods_des, direction=(1, 0, 0),
          geometry: Geometry | None = None, tip_meas=None, tip_des=None):  # fmt: skip
    g = geometry or Geometry()
    u = np.zeros(6)
    lam = np.zeros(3)
    tip = tip_position(g, PSI) if tip_meas is None else np.asarray(tip_meas, float)
    out = _control_law(
        controller.packed(), DT, np.asarray(rods_meas, float), tip, rod_jacobian(g, PSI),
        tip_jacobian(g, PSI), np.asarray(rods_des, float),
        tip if tip_des is None else np.asarray(tip_des, float),
        np.asarray(direction, float) / np.linalg.norm(direction),
        state.integral, state.prev_error, state.flags, u, lam, np.zeros(16),
    )  # fmt: skip
    return u, lam, out


def test_pid_is_eq9_step_by_step(geometry):
    gains = PIDGains(kp=200.0, ki=23.0, kd=2.4)
    ctl = Controller(gains)
    state = ServoState(np.full(6, 0.01))
    rods = rod_lengths(geometry, PSI)
    e1 = np.linspace(-1e-3, 1e-3, 6)
    u1, _, (_, kp, kd) = _step(ctl, state, rods, rods + e1)
    assert (kp, kd) == (200.0, 2.4)
    np.testing.assert_allclose(u1, 200.0 * e1 + 0.01)  # no derivative on the first step
    e2 = 2 * e1
    u2, _, _ = _step(ctl, state, rods, rods + e2)
    integral = 0.01 + 23.0 * e1 * DT
    np.testing.assert_allclose(u2, 200.0 * e2 + integral + 2.4 * (e2 - e1) / DT, rtol=1e-12)
    np.testing.assert_allclose(state.integral, integral + 23.0 * e2 * DT, rtol=1e-12)


def test_vg_gains_follow_eq10_with_current_lambda(geometry):
    ctl = Controller(VGGains(k1=13000.0, ki=23.0, k2=0.035))
    rods = rod_lengths(geometry, PSI)
    for direction in ((1, 0, 0), (0, 1, 0), (1, 1, 0.2)):
        _, lam, (norm, kp, kd) = _step(ctl, ServoState(), rods, rods, direction)
        expected = velocity_sensitivity(geometry, PSI, direction).norm
        assert norm == pytest.approx(expected, rel=1e-12)
        assert kp == pytest.approx(13000.0 / expected) and kd == pytest.approx(0.035 * expected)
        np.testing.assert_allclose(np.linalg.norm(lam), expected, rtol=1e-12)


def test_vg_clamps_lambda_both_ways():
    assert vg_gains(100.0, 2.0, 0.0) == (100.0 / LAMBDA_MIN, 2.0 * LAMBDA_MIN)
    assert vg_gains(100.0, 2.0, 0.05) == (1000.0, 0.2)
    assert vg_gains(100.0, 2.0, 5000.0) == (100.0 / LAMBDA_MAX, 2.0 * LAMBDA_MAX)
    assert vg_gains(100.0, 2.0, 10.0) == (10.0, 20.0)


def test_vg_in_the_loop_clamps_at_the_singular_direction():
    """At the straight arm along Z, |Lambda| = 0: the servo uses the lower clamp 0.1."""
    g = Geometry()
    zero = np.zeros(4)
    ctl = Controller(VGGains(k1=50.0, ki=0.0, k2=3.0))
    u = np.zeros(6)
    lam = np.zeros(3)
    rods = rod_lengths(g, zero)
    state = ServoState()
    norm, kp, kd = _control_law(
        ctl.packed(), DT, rods, tip_position(g, zero), rod_jacobian(g, zero),
        tip_jacobian(g, zero), rods, tip_position(g, zero), np.array([0, 0, 1.0]),
        state.integral, state.prev_error, state.flags, u, lam, np.zeros(16),
    )  # fmt: skip
    assert norm == 0.0 and kp == 50.0 / LAMBDA_MIN and kd == 3.0 * LAMBDA_MIN


def test_output_saturates_and_integral_stops_winding_up(geometry):
    ctl = Controller(PIDGains(kp=1e5, ki=1e3, kd=0.0), ServoSettings(voltage_limit_v=5.0))
    state = ServoState()
    rods = rod_lengths(geometry, PSI)
    err = np.array([1e-3, -1e-3, 1e-3, 0.0, 1e-6, -1e-6])
    for _ in range(100):
        u, _, _ = _step(ctl, state, rods, rods + err)
    np.testing.assert_allclose(u[:3], [5.0, -5.0, 5.0])
    np.testing.assert_allclose(state.integral[:3], 0.0)  # saturated rods did not integrate
    np.testing.assert_allclose(state.integral[4:], 1e3 * err[4:] * DT * 100)  # others did


def test_task_space_error_is_tip_error_through_eq4(geometry):
    ctl = Controller(PIDGains(kp=1.0, ki=0.0, kd=0.0), ServoSettings(error_source="task"))
    dx = np.array([1e-4, -2e-4, 5e-5])
    tip = tip_position(geometry, PSI)
    u, _, _ = _step(ctl, ServoState(), rod_lengths(geometry, PSI), rod_lengths(geometry, PSI),
                    tip_meas=tip, tip_des=tip + dx)  # fmt: skip
    jx = tip_jacobian(geometry, PSI)
    expected = rod_jacobian(geometry, PSI) @ jx.T @ np.linalg.solve(jx @ jx.T, dx)
    np.testing.assert_allclose(u, expected, rtol=1e-9)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: PIDGains(kp=-1, ki=0, kd=0), "kp"),
        (lambda: PIDGains(kp=float("nan"), ki=0, kd=0), "kp"),
        (lambda: VGGains(k1=1, ki=float("inf"), k2=0), "ki"),
        (lambda: ServoSettings(voltage_limit_v=0), "voltage_limit_v"),
        (lambda: ServoSettings(error_source="tracker"), "error_source"),
    ],
)
def test_bad_controller_parameters_are_refused(make, field):
    with pytest.raises(InvalidParameter) as err:
        make()
    assert err.value.name == field


def test_a_wound_up_integral_unwinds_while_the_output_is_still_saturated(geometry):
    """Anti-windup's other side (issue 18): with the integral wound up positive and the
    error now negative, the output stays at +limit but the integral must integrate the
    (negative) error, else it would hold the rods against the limit for ever."""
    ctl = Controller(PIDGains(kp=1e3, ki=1e4, kd=0.0), ServoSettings(voltage_limit_v=5.0))
    state = ServoState()
    state.integral[:] = 20.0
    rods = rod_lengths(geometry, PSI)
    err = -1e-4  # kp e = -0.1 V: raw = 19.9 V, still saturated positive
    before = state.integral.copy()
    for k in range(1, 11):
        u, _, _ = _step(ctl, state, rods, rods + err)
        np.testing.assert_allclose(u, 5.0)
        np.testing.assert_allclose(state.integral, before + k * 1e4 * err * DT, rtol=1e-12)
    # and far enough the other way, it ends up unsaturated and tracking
    state.integral[:] = 0.0
    u, _, _ = _step(ctl, state, rods, rods + err)
    np.testing.assert_allclose(u, 1e3 * err, rtol=1e-12)


def test_the_compiled_law_clamps_lambda_at_its_upper_bound(geometry):
    """The |Lambda| clamp's upper end through the compiled kernel the loop runs (the
    Python helper vg_gains is tested above): with the bound set below this pose's
    |Lambda|, kp = k1 / bound and kd = k2 bound, and the true |Lambda| is still
    reported."""
    ctl = Controller(VGGains(k1=1000.0, ki=0.0, k2=0.5))
    packed = ctl.packed().copy()
    true = velocity_sensitivity(geometry, PSI, (1, 0, 0)).norm
    bound = true / 2
    packed[C_LMAX] = bound
    u, lam = np.zeros(6), np.zeros(3)
    state = ServoState()
    rods = rod_lengths(geometry, PSI)
    norm, kp, kd = _control_law(
        packed, DT, rods, tip_position(geometry, PSI), rod_jacobian(geometry, PSI),
        tip_jacobian(geometry, PSI), rods, tip_position(geometry, PSI), np.array([1.0, 0, 0]),
        state.integral, state.prev_error, state.flags, u, lam, np.zeros(16),
    )  # fmt: skip
    assert norm == pytest.approx(true, rel=1e-12)
    assert kp == pytest.approx(1000.0 / bound) and kd == pytest.approx(0.5 * bound)
    assert ctl.packed()[C_LMAX] == LAMBDA_MAX  # the real bound, which the edit above replaced
