"""ROS2 at the control period against a fine RK4 reference; why not plain RK4."""

from __future__ import annotations

import numpy as np

from vgc_core import Simulator, tip_position

START = np.array([0.1, -0.2, -0.15, 0.25])
VOLTS = np.array([0.01, -0.004, -0.006, 0.008, -0.002, -0.006])


def _run(sim: Simulator, dt: float, seconds: float) -> np.ndarray:
    sim.reset(START)
    for _ in range(int(round(seconds / dt))):
        sim.advance(VOLTS, dt)
    return sim.state.copy()


def test_ros2_at_1ms_matches_fine_rk4(geometry):
    reference = _run(Simulator(integrator="rk4", substeps=100), 1e-3, 0.3)  # h = 10 us
    ros2 = _run(Simulator(), 1e-3, 0.3)
    tip_gap = np.linalg.norm(
        tip_position(geometry, ros2[:4]) - tip_position(geometry, reference[:4])
    )
    assert np.linalg.norm(reference[:4] - START) > 0.01  # it moved
    assert tip_gap < 20e-6  # within 20 um after 0.3 s of motion


def test_ros2_converges_at_second_order():
    reference = _run(Simulator(integrator="rk4", substeps=200), 1e-3, 0.2)
    errors = [np.linalg.norm(_run(Simulator(substeps=s), 1e-3, 0.2)[:4] - reference[:4])
              for s in (1, 2, 4)]  # fmt: skip
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0


def test_explicit_rk4_at_the_control_period_diverges():
    """The reason for the implicit method: the plant's fastest pole is ~ -2e4 1/s."""
    state = _run(Simulator(integrator="rk4", substeps=1), 1e-3, 0.05)
    assert not np.all(np.isfinite(state)) or np.max(np.abs(state)) > 1e3
