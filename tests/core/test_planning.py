"""Trial planning: the planned configurations follow the path, and bad paths are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vgc_core import (
    Geometry,
    InvalidParameter,
    Limits,
    StepPath,
    UnreachablePath,
    WaypointPath,
    default_path,
    plan_trial,
    rod_lengths_batch,
    tip_position,
    tip_position_batch,
)
from vgc_core.defaults import DEFAULT_DURATION_S
from vgc_core.kinematics import SINGULAR_SIGMA

RATE = 1000.0
STRAIGHT = (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("kind", ["line", "circle", "spiral"])
def test_default_paths_are_planned_onto_the_path(geometry: Geometry, kind: str) -> None:
    path = default_path(kind)
    duration = DEFAULT_DURATION_S[kind]
    plan = plan_trial(geometry, path, RATE, duration)
    limits = Limits()

    assert plan.steps == int(round(duration * RATE))
    assert plan.dt == pytest.approx(1.0 / RATE)
    np.testing.assert_allclose(plan.t, np.arange(plan.steps) / RATE)
    assert plan.config_desired.shape == (plan.steps, 4)
    assert plan.rods_desired.shape == (plan.steps, 6)

    # the planned tip is on the desired path
    tips = tip_position_batch(geometry, plan.config_desired)
    assert np.max(np.linalg.norm(tips - plan.x_desired, axis=1)) <= limits.ik_tolerance_m
    # and the desired samples are the path's own
    smp = path.sample(plan.t, duration, lambda psi: tip_position(geometry, psi))
    np.testing.assert_array_equal(plan.x_desired, smp.position)
    np.testing.assert_array_equal(plan.v_desired, smp.velocity)
    np.testing.assert_array_equal(plan.direction, smp.direction)

    # the planned rods are the rod lengths of the planned configurations
    np.testing.assert_allclose(
        plan.rods_desired, rod_lengths_batch(geometry, plan.config_desired), rtol=0, atol=1e-15
    )

    # within the limits the planner promises
    assert np.max(np.abs(plan.config_desired)) <= limits.max_platform_angle_rad
    steps = np.max(np.abs(np.diff(plan.config_desired, axis=0)))
    assert steps <= limits.max_config_step_rad
    # paths with a start configuration start exactly there
    start = path.start_config()
    if start is not None:
        np.testing.assert_array_equal(plan.start_config, start)


@pytest.mark.parametrize(("rate", "duration"), [(500.0, 2.0), (2000.0, 0.5), (10.0, 3.0)])
def test_steps_are_duration_times_rate(geometry: Geometry, rate: float, duration: float) -> None:
    plan = plan_trial(geometry, default_path("circle"), rate, duration)
    assert plan.steps == int(round(rate * duration))
    assert plan.t[-1] == pytest.approx((plan.steps - 1) / rate)


# ------------------------------------------------------------------- refusals

# (0.1, 0, 0.8) and (0.1, 0, 0.78) are well inside the workspace; then, in less than one
# control period, the path jumps to z = 1.2 m, beyond the 0.87 m arm. Samples 0..500
# (t <= 0.5 s) lie on the reachable part; sample 501 (t = 0.501 s) is the first beyond.
_POINTS = ((0.1, 0.0, 0.8), (0.1, 0.0, 0.78), (0.1, 0.0, 1.2))
_TIMES = (0.0, 0.5, 0.5005)


def test_unreachable_waypoint_is_refused_at_its_first_sample(geometry: Geometry) -> None:
    path = WaypointPath(points_m=_POINTS, times_s=_TIMES)
    with pytest.raises(UnreachablePath) as info:
        plan_trial(geometry, path, RATE, 1.0)
    err = info.value
    first_bad = 501
    assert err.index == first_bad
    assert err.time_s == pytest.approx(first_bad / RATE)
    np.testing.assert_allclose(err.point_m, _POINTS[2])
    message = str(err)
    assert "t = 0.501 s" in message
    assert "[0.1000, 0.0000, 1.2000]" in message
    assert "reachable" in message

    # everything before it can be planned: the same samples without the jump are accepted
    prefix = WaypointPath(points_m=_POINTS[:2], times_s=_TIMES[:2])
    plan = plan_trial(geometry, prefix, RATE, (first_bad) / RATE)
    assert plan.steps == first_bad
    np.testing.assert_allclose(plan.x_desired[-1], _POINTS[1])


def test_first_waypoint_out_of_reach_is_refused(geometry: Geometry) -> None:
    path = WaypointPath(points_m=((0.0, 0.0, 1.2), (0.1, 0.0, 0.8)))
    with pytest.raises(UnreachablePath) as info:
        plan_trial(geometry, path, RATE, 1.0)
    assert info.value.index == 0
    assert "first point" in str(info.value)


def test_step_along_z_from_the_straight_arm_is_refused_as_singular(geometry: Geometry) -> None:
    path = StepPath(start=STRAIGHT, displacement_m=(0.0, 0.0, 0.005))
    with pytest.raises(UnreachablePath) as info:
        plan_trial(geometry, path, RATE, 0.5)
    assert "singular" in str(info.value)
    assert info.value.index > 0  # the start itself is fine


def test_small_step_along_x_from_the_straight_arm_uses_damped_least_squares(
    geometry: Geometry,
) -> None:
    # The straight arm is singular (J_xpsi has no Z row), yet a sideways move is possible:
    # the damped inverse takes it. 1 mm keeps the target within the tolerance of the arm's
    # reach (|x| - L = (1 mm)^2 / (2 L) ~ 0.6 um < 1 um); see the next test for 5 mm.
    path = StepPath(start=STRAIGHT, displacement_m=(0.001, 0.0, 0.0))
    plan = plan_trial(geometry, path, RATE, 0.5)
    assert plan.min_sigma < SINGULAR_SIGMA
    tips = tip_position_batch(geometry, plan.config_desired)
    assert np.max(np.linalg.norm(tips - plan.x_desired, axis=1)) <= Limits().ik_tolerance_m
    np.testing.assert_allclose(
        plan.x_desired[-1], tip_position(geometry, np.zeros(4)) + [0.001, 0, 0]
    )
    # the arm really bends towards +X (beta angles), not about X
    assert plan.config_desired[-1, 1] + plan.config_desired[-1, 3] > 0.0
    np.testing.assert_allclose(plan.config_desired[:, [0, 2]], 0.0, atol=1e-12)


def test_step_along_x_from_the_straight_arm_beyond_reach_is_refused(geometry: Geometry) -> None:
    # A 5 mm horizontal step at the straight arm's height ends sqrt(L^2 + d^2) - L ~ 14 um
    # beyond the arm's reach |tip| <= L (fixed strut heights): no configuration reaches it,
    # so it must be refused no later than the first sample further than tolerance out.
    geometry_length = geometry.total_length_m
    path = StepPath(start=STRAIGHT, displacement_m=(0.005, 0.0, 0.0))
    with pytest.raises(UnreachablePath) as info:
        plan_trial(geometry, path, RATE, 0.5)
    t = np.arange(500) / RATE
    smp = path.sample(t, 0.5, lambda psi: tip_position(geometry, psi))
    beyond = np.linalg.norm(smp.position, axis=1) - geometry_length > Limits().ik_tolerance_m
    assert info.value.index <= int(np.argmax(beyond))
    assert info.value.index > 0


def test_path_beyond_the_platform_angle_limit_is_refused(geometry: Geometry) -> None:
    path = default_path("line")
    limit = 0.2
    # where the unlimited plan first bends a platform beyond the limit
    free = plan_trial(geometry, path, RATE, 10.0)
    over = np.abs(free.config_desired) > limit
    assert over.any()
    k, j = (int(v) for v in np.argwhere(over)[0])
    name = ("alpha1", "beta1", "alpha2", "beta2")[j]

    with pytest.raises(UnreachablePath) as info:
        plan_trial(geometry, path, RATE, 10.0, Limits(max_platform_angle_rad=limit))
    err = info.value
    assert err.index == k
    assert f"{name} = {free.config_desired[k, j]:.3f} rad" in str(err)
    assert "0.200 rad" in str(err)


def test_start_configuration_beyond_the_angle_limit_is_refused(geometry: Geometry) -> None:
    path = StepPath(start=(0.0, 0.3, 0.0, 0.0))
    with pytest.raises(UnreachablePath) as info:
        plan_trial(geometry, path, RATE, 0.5, Limits(max_platform_angle_rad=0.25))
    assert info.value.index == 0
    assert "start configuration" in str(info.value)
    assert "beta1" in str(info.value)


def test_too_fast_a_path_is_refused_naming_the_step(geometry: Geometry) -> None:
    # the whole default line in 0.05 s at 100 Hz: far more than 0.05 rad a step
    with pytest.raises(UnreachablePath) as info:
        plan_trial(geometry, default_path("line"), 100.0, 0.05)
    assert "control period" in str(info.value)


@pytest.mark.parametrize("rate", [0.0, -1000.0, 5.0, 20000.0, math.nan, math.inf, True, "1000"])
def test_bad_rate_is_refused(geometry: Geometry, rate) -> None:
    with pytest.raises(InvalidParameter) as info:
        plan_trial(geometry, default_path("circle"), rate, 1.0)
    assert info.value.name == "rate_hz"
    assert "rate_hz" in str(info.value)


@pytest.mark.parametrize("duration", [0.0, -1.0, math.nan, math.inf, 4000.0, False])
def test_bad_duration_is_refused(geometry: Geometry, duration) -> None:
    with pytest.raises(InvalidParameter) as info:
        plan_trial(geometry, default_path("circle"), RATE, duration)
    assert info.value.name == "duration_s"
    assert "duration_s" in str(info.value)


def test_duration_of_less_than_two_periods_is_refused(geometry: Geometry) -> None:
    with pytest.raises(InvalidParameter) as info:
        plan_trial(geometry, default_path("circle"), 10.0, 0.15)
    assert info.value.name == "duration_s"
    assert "two control periods" in str(info.value)
