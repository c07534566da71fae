"""The lumped-mass dynamics: structure of M, gravity and springs, energy, statics."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import random_configs
from vgc_core import (
    ArmDynamics,
    DirectDrive,
    Geometry,
    InvalidParameter,
    Simulator,
    dynamics_terms,
    mechanical_energy,
    rod_jacobian,
    static_equilibrium,
    static_rod_forces,
)
from vgc_core.dynamics import DAMPING_PER


def test_mass_matrix_is_symmetric_positive_definite(geometry, dynamics, rng):
    for psi in random_configs(rng, 20):
        m = dynamics_terms(geometry, dynamics, psi, np.zeros(4)).mass_matrix
        np.testing.assert_allclose(m, m.T, atol=1e-15)
        assert np.linalg.eigvalsh(m).min() > 0


def test_kinetic_energy_is_half_qdot_m_qdot_from_point_velocities(geometry, dynamics, rng):
    """K from finite-difference velocities of every mass equals 1/2 psi_dot^T M psi_dot."""
    from vgc_core import arm_frames

    for psi in random_configs(rng, 5):
        qdot = rng.normal(size=4)
        h = 1e-6
        a = arm_frames(geometry, psi + h * qdot)
        b = arm_frames(geometry, psi - h * qdot)
        v_disks = (a.positions - b.positions) / (2 * h)
        v_tip = (a.tip - b.tip) / (2 * h)
        kinetic = 0.5 * dynamics.platform_mass_kg * np.sum(v_disks[1:] ** 2)
        kinetic += 0.5 * dynamics.tip_mass_kg * np.sum(v_tip**2)
        m = dynamics_terms(geometry, dynamics, psi, np.zeros(4)).mass_matrix
        assert 0.5 * qdot @ m @ qdot == pytest.approx(kinetic, rel=1e-7)


def test_gravity_and_spring_forces_are_the_potential_gradient(geometry, dynamics, rng):
    for psi in random_configs(rng, 10):
        x = dynamics_terms(geometry, dynamics, psi, np.zeros(4)).gravity_spring
        grad = np.zeros(4)
        for c in range(4):
            e = np.zeros(4)
            e[c] = 1e-6
            grad[c] = (
                mechanical_energy(geometry, dynamics, psi + e, np.zeros(4))
                - mechanical_energy(geometry, dynamics, psi - e, np.zeros(4))
            ) / 2e-6
        np.testing.assert_allclose(x, grad, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("per", DAMPING_PER)
def test_energy_is_conserved_without_damping_and_input(geometry, per):
    """A wrong Coriolis or gravity term breaks this: the RK4 reference conserves E."""
    undamped = ArmDynamics(damping_x_nms_per_rad=0.0, damping_y_nms_per_rad=0.0, damping_per=per)
    sim = Simulator(geometry, undamped, integrator="rk4", substeps=20)
    sim.reset(np.array([0.2, -0.15, -0.25, 0.3]), np.array([0.5, -1.0, 2.0, 0.3]))
    e0 = mechanical_energy(geometry, undamped, sim.state[:4], sim.state[4:])
    energies = []
    for _ in range(500):  # 0.5 s with the arm swinging
        sim.advance(np.zeros(6), 1e-3)
        energies.append(mechanical_energy(geometry, undamped, sim.state[:4], sim.state[4:]))
    drift = np.max(np.abs(np.array(energies) - e0))
    swing = np.ptp(sim.state[:4])
    assert swing > 0.01  # it really moved
    assert drift < 1e-7 * abs(e0) + 1e-9


@pytest.mark.parametrize("per", DAMPING_PER)
def test_energy_decays_with_damping(geometry, per):
    dynamics = ArmDynamics(damping_per=per)
    sim = Simulator(geometry, dynamics)
    sim.reset(np.array([0.2, -0.15, -0.25, 0.3]), np.array([0.5, -1.0, 2.0, 0.3]))
    energies = [mechanical_energy(geometry, dynamics, sim.state[:4], sim.state[4:])]
    for _ in range(300):
        sim.advance(np.zeros(6), 1e-3)
        energies.append(mechanical_energy(geometry, dynamics, sim.state[:4], sim.state[4:]))
    assert np.all(np.diff(energies) <= 1e-12)
    assert energies[-1] < energies[0]


def _generalized_damping(geometry: Geometry, dynamics: ArmDynamics) -> np.ndarray:
    """D written out from the paper, independently of the kernels: Eq. 16 / Eq. 19 add
    c_x, c_y once per coordinate; the 'platform' reading has one damper per platform."""
    n = geometry.platforms_per_module if dynamics.damping_per == "platform" else 1
    c = [dynamics.damping_x_nms_per_rad, dynamics.damping_y_nms_per_rad] * 2
    return np.diag(n * dynamics.damping_scale * np.array(c))


def _energy_rate(geometry, dynamics, psi, vel, f=np.zeros(6), h=1e-6) -> float:
    """dE/dt along the unforced flow by central differences of ``mechanical_energy``:
    E(psi + h psi_dot, psi_dot + h psi_ddot) - E(psi - ..., psi_dot - ...) over 2h,
    with psi_ddot = M^-1 (J_lpsi^T f - bias) from the model itself."""
    t = dynamics_terms(geometry, dynamics, psi, vel)
    acc = np.linalg.solve(t.mass_matrix, t.rod_jacobian.T @ f - t.bias)
    ahead = mechanical_energy(geometry, dynamics, psi + h * vel, vel + h * acc)
    behind = mechanical_energy(geometry, dynamics, psi - h * vel, vel - h * acc)
    return (ahead - behind) / (2 * h)


@pytest.mark.parametrize("per", DAMPING_PER)
def test_dissipated_power_is_psi_dot_d_psi_dot(geometry, rng, per):
    """-dE/dt = psi_dot^T D psi_dot with D = c (coordinate) or n c (platform): a wrong
    factor of n (3 here) fails by 67% or 200%, far beyond the 1e-5 tolerance."""
    dynamics = ArmDynamics(damping_per=per, damping_scale=0.01)
    d = _generalized_damping(geometry, dynamics)
    for psi in random_configs(rng, 6, limit=0.3):
        vel = rng.normal(scale=0.5, size=4)
        power = vel @ d @ vel
        assert -_energy_rate(geometry, dynamics, psi, vel) == pytest.approx(power, rel=1e-5)


def test_rod_forces_add_their_power_to_the_balance(geometry, rng):
    """With rod forces f, dE/dt = psi_dot^T J_lpsi^T f - psi_dot^T D psi_dot."""
    dynamics = ArmDynamics()
    psi, vel, f = np.array([0.1, -0.2, 0.15, 0.05]), rng.normal(size=4), rng.normal(size=6)
    inflow = vel @ rod_jacobian(geometry, psi).T @ f
    loss = vel @ _generalized_damping(geometry, dynamics) @ vel
    rate = _energy_rate(geometry, dynamics, psi, vel, f)
    assert rate == pytest.approx(inflow - loss, rel=1e-5)


@pytest.mark.parametrize("per", DAMPING_PER)
def test_simulated_energy_loss_is_the_integrated_damping_power(geometry, per):
    """Over 0.2 s of free motion the energy the simulator loses is the time integral of
    psi_dot^T D psi_dot (trapezoid on a fine RK4 run): the integrator's path too."""
    dynamics = ArmDynamics(damping_per=per, damping_scale=0.01)
    d = _generalized_damping(geometry, dynamics)
    sim = Simulator(geometry, dynamics, integrator="rk4", substeps=20)
    sim.reset(np.array([0.2, -0.15, -0.25, 0.3]), np.array([0.5, -1.0, 2.0, 0.3]))
    e0 = mechanical_energy(geometry, dynamics, sim.state[:4], sim.state[4:])
    powers = [sim.state[4:] @ d @ sim.state[4:]]
    for _ in range(400):
        sim.advance(np.zeros(6), 5e-4)
        powers.append(sim.state[4:] @ d @ sim.state[4:])
    lost = e0 - mechanical_energy(geometry, dynamics, sim.state[:4], sim.state[4:])
    dissipated = np.sum(0.5 * (np.array(powers[1:]) + np.array(powers[:-1]))) * 5e-4
    assert lost > 0.01 * e0  # the dampers did work
    assert lost == pytest.approx(dissipated, rel=1e-4)


def test_damping_per_is_checked_and_recorded():
    with pytest.raises(InvalidParameter, match="damping_per.*coordinate or platform"):
        ArmDynamics(damping_per="disk")
    assert ArmDynamics().damping_per == "coordinate"
    assert ArmDynamics(damping_per="platform").to_dict()["damping_per"] == "platform"


def test_arm_settles_where_statics_predict(geometry, dynamics):
    """Constant voltages: the simulated arm comes to rest at the static equilibrium."""
    plant = DirectDrive()
    sim = Simulator(geometry, dynamics, plant)
    volts = np.array([0.002, -0.001, -0.001, 0.0015, -0.0005, -0.001])
    forces = volts * plant.force_per_volt
    expected = static_equilibrium(geometry, dynamics, forces)
    assert np.linalg.norm(expected) > 0.01  # a real bend, not the straight arm
    sim.reset(np.zeros(4))
    for _ in range(400):  # Table 1's dampers are slow (c/k ~ 6 s): 1 s steps, L-stable
        sim.advance(volts, 1.0)
    settled = sim.state.copy()
    for _ in range(2000):  # and it stays there at the control period
        sim.advance(volts, 1e-3)
    np.testing.assert_allclose(settled[:4], expected, atol=1e-8)
    np.testing.assert_allclose(sim.state[:4], expected, atol=1e-8)
    np.testing.assert_allclose(sim.state[4:], 0.0, atol=1e-8)


def test_static_rod_forces_hold_the_arm(geometry, dynamics):
    psi = np.array([0.05, -0.12, 0.1, 0.2])
    f = static_rod_forces(geometry, dynamics, psi)
    x = dynamics_terms(geometry, dynamics, psi, np.zeros(4)).gravity_spring
    np.testing.assert_allclose(rod_jacobian(geometry, psi).T @ f, x, atol=1e-10)
    sim = Simulator(geometry, dynamics)
    sim.reset(psi)
    for _ in range(2000):
        sim.advance(sim.holding_voltages(psi), 1e-3)
    np.testing.assert_allclose(sim.state[:4], psi, atol=1e-9)


def test_bad_dynamics_parameters_are_refused():
    with pytest.raises(InvalidParameter, match="platform_mass_kg"):
        ArmDynamics(platform_mass_kg=0.0)
    with pytest.raises(InvalidParameter, match="spring_x"):
        ArmDynamics(spring_x_nm_per_rad=-1.0)


def test_geometry_fixture_is_the_paper_default(geometry: Geometry):
    assert geometry.total_length_m == pytest.approx(0.87)
    assert geometry.platform_count == 6
