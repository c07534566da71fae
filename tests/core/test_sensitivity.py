"""Velocity sensitivity (Eq. 8) against its definition, its singular limit and maps."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import random_configs
from vgc_core import (
    Geometry,
    InvalidParameter,
    rod_lengths,
    sensitivity_norm_batch,
    tip_jacobian,
    tip_position,
    velocity_sensitivity,
    workspace_map,
)


def test_norm_is_tip_motion_per_rod_motion_along_the_min_norm_step(geometry: Geometry, rng):
    """|Lambda| = |dx| / |dl| for a small step dpsi = J^+ d eps (Eq. 8 with Eq. 4)."""
    for psi in random_configs(rng, 20, limit=0.4):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        jx = tip_jacobian(geometry, psi)
        dpsi = jx.T @ np.linalg.solve(jx @ jx.T, d) * 1e-7
        dx = tip_position(geometry, psi + dpsi) - tip_position(geometry, psi - dpsi)
        dl = rod_lengths(geometry, psi + dpsi) - rod_lengths(geometry, psi - dpsi)
        s = velocity_sensitivity(geometry, psi, d)
        assert s.norm == pytest.approx(np.linalg.norm(dx) / np.linalg.norm(dl), rel=1e-6)
        np.testing.assert_allclose(s.vector, d * s.norm)


def test_depends_on_direction_at_one_configuration(geometry: Geometry):
    psi = [0, -np.pi / 24, 0, np.pi / 12]  # the paper's point A (Sec. 3.3.3)
    ax = velocity_sensitivity(geometry, psi, "x").norm
    ay = velocity_sensitivity(geometry, psi, "y").norm
    assert ay > 1.5 * ax  # the phenomenon of Sec. 3.3.3 (paper: 2.67x; docs/model.md)


def test_straight_arm_has_zero_sensitivity_along_z_and_finite_along_x(geometry: Geometry):
    zero = np.zeros(4)
    assert velocity_sensitivity(geometry, zero, "z").norm == 0.0
    assert 1.0 < velocity_sensitivity(geometry, zero, "x").norm < 1e3
    assert 1.0 < velocity_sensitivity(geometry, zero, "y").norm < 1e3
    # approaching the singularity the Z sensitivity falls continuously to 0
    values = [velocity_sensitivity(geometry, [0, b, 0, b], "z").norm for b in (0.2, 0.05, 0.01)]
    assert values[0] > values[1] > values[2] > 0.0


def test_batch_equals_single(geometry: Geometry, rng):
    psis = random_configs(rng, 30)
    dirs = rng.normal(size=(30, 3))
    norms, tips = sensitivity_norm_batch(geometry, psis, dirs)
    for i in range(30):
        assert norms[i] == pytest.approx(
            velocity_sensitivity(geometry, psis[i], dirs[i]).norm, rel=1e-12
        )
        np.testing.assert_array_equal(tips[i], tip_position(geometry, psis[i]))


def test_workspace_map_covers_the_straight_configuration(geometry: Geometry):
    m = workspace_map(geometry, "z", points_per_axis=5, plane="xz")
    assert m.configs.shape == (25, 4) and m.tips.shape == (25, 3)
    straight = np.all(m.configs == 0, axis=1)
    assert straight.sum() == 1 and m.lambda_norm[straight][0] == 0.0
    assert np.all(m.lambda_norm[~straight] > 0)
    full = workspace_map(geometry, "x", points_per_axis=3)
    assert full.configs.shape == (81, 4)


@pytest.mark.parametrize("bad", ["w", "1,2", "0,0,0", "nan,0,0"])
def test_bad_direction_is_refused(geometry: Geometry, bad):
    with pytest.raises(InvalidParameter, match="direction"):
        velocity_sensitivity(geometry, np.zeros(4), bad)
