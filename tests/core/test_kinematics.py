"""Forward kinematics, rod lengths, exact Jacobians and the minimum-norm inverse."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.conftest import random_configs
from vgc_core import (
    Geometry,
    InvalidParameter,
    arm_frames,
    min_norm_inverse,
    rod_jacobian,
    rod_jacobian_batch,
    rod_lengths,
    rod_lengths_batch,
    rod_polylines,
    rod_velocity,
    tip_jacobian,
    tip_jacobian_batch,
    tip_position,
    tip_position_batch,
)
from vgc_core.kinematics import DLS_DAMPING, SINGULAR_SIGMA


def _central_difference(fn, psi: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for c in range(4):
        e = np.zeros(4)
        e[c] = eps
        cols.append((fn(psi + e) - fn(psi - e)) / (2 * eps))
    return np.stack(cols, axis=-1)


def test_straight_arm_points_up_with_equal_rods(geometry: Geometry) -> None:
    psi = np.zeros(4)
    np.testing.assert_allclose(tip_position(geometry, psi), [0, 0, geometry.total_length_m])
    lengths = rod_lengths(geometry, psi)
    np.testing.assert_allclose(lengths[:3], geometry.module_lengths_m[0])
    np.testing.assert_allclose(lengths[3:], sum(geometry.module_lengths_m))


def test_bending_beta_moves_tip_along_x_and_alpha_along_minus_y(geometry: Geometry) -> None:
    x_beta = tip_position(geometry, [0, 0.1, 0, 0.1])
    x_alpha = tip_position(geometry, [0.1, 0, 0.1, 0])
    assert x_beta[0] > 0.05 and abs(x_beta[1]) < 1e-12
    assert x_alpha[1] < -0.05 and abs(x_alpha[0]) < 1e-12


def test_tip_jacobian_matches_central_differences(geometry: Geometry, rng) -> None:
    for psi in random_configs(rng, 40):
        exact = tip_jacobian(geometry, psi)
        numeric = _central_difference(lambda p: tip_position(geometry, p), psi)
        assert np.max(np.abs(exact - numeric)) <= 1e-6 * np.max(np.abs(exact))


def test_rod_jacobian_matches_central_differences(geometry: Geometry, rng) -> None:
    for psi in random_configs(rng, 40):
        exact = rod_jacobian(geometry, psi)
        numeric = _central_difference(lambda p: rod_lengths(geometry, p), psi)
        assert np.max(np.abs(exact - numeric)) <= 1e-6 * np.max(np.abs(exact))


def test_jacobians_hold_for_other_geometries(rng) -> None:
    geometry = Geometry(platforms_per_module=5, module_lengths_m=(0.3, 0.5), tip_offset_m=0.04,
                        rod_radius_m=0.01, module2_rod_phase_rad=0.3)  # fmt: skip
    for psi in random_configs(rng, 10):
        for fn, jac in ((tip_position, tip_jacobian), (rod_lengths, rod_jacobian)):
            exact = jac(geometry, psi)
            numeric = _central_difference(lambda p, fn=fn: fn(geometry, p), psi)
            assert np.max(np.abs(exact - numeric)) <= 1e-6 * np.max(np.abs(exact))


def test_module1_rods_do_not_depend_on_module2_angles(geometry: Geometry, rng) -> None:
    for psi in random_configs(rng, 5):
        jl = rod_jacobian(geometry, psi)
        assert np.all(jl[:3, 2:] == 0.0)
        assert np.any(jl[3:, :2] != 0.0)  # module-2 rods run through module 1


def test_batched_results_equal_single_results(geometry: Geometry, rng) -> None:
    psis = random_configs(rng, 64)
    tips = tip_position_batch(geometry, psis)
    jxs = tip_jacobian_batch(geometry, psis)
    lens = rod_lengths_batch(geometry, psis)
    jls = rod_jacobian_batch(geometry, psis)
    for i, psi in enumerate(psis):
        np.testing.assert_array_equal(tips[i], tip_position(geometry, psi))
        np.testing.assert_array_equal(jxs[i], tip_jacobian(geometry, psi))
        np.testing.assert_array_equal(lens[i], rod_lengths(geometry, psi))
        np.testing.assert_array_equal(jls[i], rod_jacobian(geometry, psi))


def test_straight_arm_is_singular_along_z(geometry: Geometry) -> None:
    jx = tip_jacobian(geometry, np.zeros(4))
    np.testing.assert_allclose(jx[2], 0.0, atol=1e-15)
    assert np.linalg.matrix_rank(jx @ jx.T) == 2


def test_min_norm_inverse_is_eq3_away_from_singularities(geometry: Geometry, rng) -> None:
    for psi in random_configs(rng, 20, limit=0.4):
        jx = tip_jacobian(geometry, psi)
        if np.linalg.svd(jx, compute_uv=False).min() < 2 * SINGULAR_SIGMA:
            continue
        xdot = rng.normal(size=3)
        expected = jx.T @ np.linalg.solve(jx @ jx.T, xdot)
        np.testing.assert_allclose(min_norm_inverse(jx, xdot), expected, rtol=1e-10, atol=1e-12)


def test_min_norm_inverse_stays_bounded_at_the_singularity(geometry: Geometry) -> None:
    jx = tip_jacobian(geometry, np.zeros(4))
    along_z = min_norm_inverse(jx, np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(along_z, 0.0, atol=1e-12)  # Z is lost: no motion
    along_x = min_norm_inverse(jx, np.array([1.0, 0.0, 0.0]))
    # X is still possible; damping DLS_DAMPING shrinks it only by sigma^2/(sigma^2+rho^2)
    sigma_x = np.linalg.svd(jx, compute_uv=False)[0]
    exact = np.linalg.pinv(jx) @ np.array([1.0, 0.0, 0.0])
    shrink = sigma_x**2 / (sigma_x**2 + DLS_DAMPING**2)
    np.testing.assert_allclose(along_x, exact * shrink, rtol=1e-9)
    # near the singularity the inverse stays finite and continuous
    near = min_norm_inverse(tip_jacobian(geometry, [0, 1e-7, 0, 0]), np.array([0, 0, 1.0]))
    assert np.all(np.isfinite(near)) and np.linalg.norm(near) < 1.0 / DLS_DAMPING


def test_rod_velocity_is_eq4(geometry: Geometry) -> None:
    psi = np.array([0.05, -0.1, 0.2, 0.07])
    xdot = np.array([0.01, -0.02, 0.005])
    jx = tip_jacobian(geometry, psi)
    expected = rod_jacobian(geometry, psi) @ jx.T @ np.linalg.solve(jx @ jx.T, xdot)
    np.testing.assert_allclose(rod_velocity(geometry, psi, xdot), expected, rtol=1e-10)


def test_frames_and_rod_polylines_are_consistent(geometry: Geometry) -> None:
    psi = np.array([0.1, -0.2, 0.15, 0.1])
    frames = arm_frames(geometry, psi)
    n = geometry.platforms_per_module
    assert frames.positions.shape == (2 * n + 1, 3)
    for rot in frames.rotations:
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(frames.tip, tip_position(geometry, psi))
    # each platform sits one strut height above the disk below it
    steps = np.linalg.norm(np.diff(frames.positions, axis=0), axis=1)
    np.testing.assert_allclose(steps, geometry.strut_height_m(0), rtol=1e-12)
    # the rod polylines' segment lengths add up to the rod lengths
    lines = rod_polylines(geometry, psi)
    seg = np.linalg.norm(np.diff(lines, axis=1), axis=2).sum(axis=1)
    np.testing.assert_allclose(seg, rod_lengths(geometry, psi), rtol=1e-12)


def test_paper_tip_positions_are_close_for_two_of_three_points(geometry: Geometry) -> None:
    """docs/model.md: Point 1 and point A of Sec. 3.3 within 5 mm; point 2 not (see doc)."""
    p1 = tip_position(geometry, [0, -math.pi / 64, 0, math.pi / 60])
    pa = tip_position(geometry, [0, -math.pi / 24, 0, math.pi / 12])
    assert np.linalg.norm(p1 - [-0.0632, 0, 0.8665]) < 0.002
    assert np.linalg.norm(pa - [-0.1068, 0, 0.8496]) < 0.006


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"platforms_per_module": 0}, "platforms_per_module"),
        ({"module_lengths_m": (0.4,)}, "module_lengths_m"),
        ({"rod_radius_m": float("nan")}, "rod_radius_m"),
        ({"platforms_per_module": 1}, "platforms_per_module"),
    ],
)
def test_bad_geometry_is_refused_with_the_field_named(kwargs, name) -> None:
    with pytest.raises(InvalidParameter) as err:
        Geometry(**kwargs)
    assert err.value.name == name and "expected" in str(err.value)


def test_bad_configuration_is_refused(geometry: Geometry) -> None:
    with pytest.raises(InvalidParameter, match="psi"):
        tip_position(geometry, [0, 0, 0])
    with pytest.raises(InvalidParameter, match="finite"):
        rod_lengths(geometry, [0, math.nan, 0, 0])
