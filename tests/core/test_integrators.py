"""The integrators at the control period against a fine RK4 reference: the default
(exponential) and ROS2, open and closed loop; why not plain RK4."""

from __future__ import annotations

import numpy as np
import pytest

from vgc_core import CirclePath, Controller, ControlLoop, Geometry, Simulator, tip_position
from vgc_core.defaults import paper_gains
from vgc_core.paths import SpiralPath
from vgc_core.planning import plan_trial

START = np.array([0.1, -0.2, -0.15, 0.25])
VOLTS = np.array([0.01, -0.004, -0.006, 0.008, -0.002, -0.006])


def _run(sim: Simulator, dt: float, seconds: float) -> np.ndarray:
    sim.reset(START)
    for _ in range(int(round(seconds / dt))):
        sim.advance(VOLTS, dt)
    return sim.state.copy()


def test_ros2_at_1ms_matches_fine_rk4(geometry):
    reference = _run(Simulator(integrator="rk4", substeps=100), 1e-3, 0.3)  # h = 10 us
    ros2 = _run(Simulator(integrator="ros2"), 1e-3, 0.3)
    tip_gap = np.linalg.norm(
        tip_position(geometry, ros2[:4]) - tip_position(geometry, reference[:4])
    )
    assert np.linalg.norm(reference[:4] - START) > 0.01  # it moved
    assert tip_gap < 20e-6  # within 20 um after 0.3 s of motion


def test_ros2_converges_at_second_order():
    reference = _run(Simulator(integrator="rk4", substeps=200), 1e-3, 0.2)
    errors = [np.linalg.norm(_run(Simulator(integrator="ros2", substeps=s), 1e-3, 0.2)[:4]
                             - reference[:4])
              for s in (1, 2, 4)]  # fmt: skip
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0


def test_explicit_rk4_at_the_control_period_diverges():
    """The reason for the implicit method: the plant's fastest pole is ~ -2e4 1/s."""
    state = _run(Simulator(integrator="rk4", substeps=1), 1e-3, 0.05)
    assert not np.all(np.isfinite(state)) or np.max(np.abs(state)) > 1e3


def test_the_default_is_the_exponential_step():
    assert Simulator().integrator == "exponential"
    assert Simulator().describe()["integrator"] == "exponential"


def test_one_exponential_step_is_close_to_the_exact_one():
    """One 1 ms step from a moving state with new forces (what every control step is):
    the exponential step's error is that of holding the slow terms (a few tenths of a
    micro-radian), ROS2's that of not resolving the arm's quarter-millisecond velocity
    relaxation (tens of micro-radians)."""

    def step(sim: Simulator) -> np.ndarray:
        sim.reset(START)
        sim.state[4:8] = [0.5, -0.3, 0.2, 0.4]
        sim.advance(VOLTS * 10.0, 1e-3)
        return sim.state.copy()

    exact = step(Simulator(integrator="rk4", substeps=2000))  # h = 0.5 us
    expo = np.max(np.abs(step(Simulator())[:4] - exact[:4]))
    ros2 = np.max(np.abs(step(Simulator(integrator="ros2"))[:4] - exact[:4]))
    assert np.max(np.abs(exact[:4] - START)) > 1e-4  # it moved
    assert expo < 6e-7
    assert ros2 > 20 * expo


def test_exponential_converges_at_first_order_in_the_held_terms():
    """0.2 s of a smooth open-loop motion under constant voltages: holding the slow terms
    over a step costs first order (8 micro-radians at 1 ms; ROS2, second order, is
    better here at 0.6). Closed loop, where the voltages change every step, the
    exponential step is the accurate one (the tests below)."""
    reference = _run(Simulator(integrator="rk4", substeps=200), 1e-3, 0.2)
    errors = [np.linalg.norm(_run(Simulator(substeps=s), 1e-3, 0.2)[:4] - reference[:4])
              for s in (1, 4, 16)]  # fmt: skip
    assert errors[0] < 2e-5
    assert errors[0] / errors[1] > 3.0 and errors[1] / errors[2] > 3.0


CLOSED_LOOP = [("circle", "pid"), ("circle", "vg"), ("spiral", "pid"), ("spiral", "vg")]


@pytest.fixture(scope="module")
def fine_reference():
    """Mean S and RMS error of the paper's 10 s trials integrated by RK4 at 50 us
    (converged: RK4 at 25 us gives the same S and RMS to 2e-6 on these paths)."""
    out = {}
    for path, law in CLOSED_LOOP:
        out[(path, law)] = _trial(Simulator(integrator="rk4", substeps=20), path, law)
    return out


def _trial(sim: Simulator, path: str, law: str) -> tuple[float, float]:
    shape = CirclePath() if path == "circle" else SpiralPath()
    plan = plan_trial(Geometry(), shape, 1000.0, 10.0)
    r = ControlLoop(sim, Controller(paper_gains(path, law)), plan).run()
    assert r.status == "completed" and r.mean_S is not None and r.rms_error_m is not None
    return r.mean_S, r.rms_error_m


@pytest.mark.parametrize(("path", "law"), CLOSED_LOOP)
def test_the_default_step_gives_the_converged_closed_loop_scores(fine_reference, path, law):
    """Mean S within 0.1 % and the RMS error within 0.5 % of the fine reference."""
    s_ref, rms_ref = fine_reference[(path, law)]
    s, rms = _trial(Simulator(), path, law)
    assert abs(s - s_ref) / s_ref < 1e-3
    assert abs(rms - rms_ref) / rms_ref < 5e-3


def test_ros2_at_the_control_period_overstates_an_oscillating_pid(fine_reference):
    """Why the default changed: on the circle the paper's PID rings, and one ROS2 step
    per millisecond inflates its mean S by tens of percent (measured +65 % over 10 s),
    which would flatter VG in every comparison."""
    s_ref, _ = fine_reference[("circle", "pid")]
    s, _ = _trial(Simulator(integrator="ros2"), "circle", "pid")
    assert s > 1.3 * s_ref
