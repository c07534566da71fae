"""Plant models: the two-mass drive against a fine RK4 reference, its energy, and
every non-ideality (friction, backlash, encoder, disturbance, tip noise)."""

from __future__ import annotations

import numpy as np
import pytest

from vgc_core import (
    ArmDynamics,
    CirclePath,
    Controller,
    ControlLoop,
    DirectDrive,
    Geometry,
    InvalidParameter,
    PIDGains,
    ServoSettings,
    Simulator,
    TwoMassDrive,
    make_plant,
    plan_trial,
    rod_lengths,
    run_trial,
    sample_stride,
    tip_position,
)
from vgc_core.backends.simulator import batch_scores
from vgc_core.defaults import paper_gains
from vgc_core.plants import disturbance_forces, reflected_screw_mass, total_energy

START = np.array([0.1, -0.2, -0.15, 0.25])
VOLTS = np.array([0.01, -0.004, -0.006, 0.008, -0.002, -0.006])
G = Geometry()


def _open_loop(sim: Simulator, seconds: float, volts: np.ndarray = VOLTS) -> np.ndarray:
    sim.reset(START)
    for _ in range(int(round(seconds / 1e-3))):
        sim.advance(volts, 1e-3)
    return sim.state.copy()


def _tip_gap(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(tip_position(G, a[:4]) - tip_position(G, b[:4])))


@pytest.fixture(scope="module")
def circle_plan():
    return plan_trial(G, CirclePath(), 1000.0, 1.5)


def _stable_pid() -> Controller:
    """A tenth of Table 2's circle PID: Table 2's own gains make the two-mass loop
    unstable (kd K_m dt / m_m ~ 4.6, beyond a 1 kHz derivative's limit on 5 kg)."""
    g = paper_gains("circle", "pid")
    return Controller(PIDGains(kp=g.kp / 10, ki=g.ki / 10, kd=g.kd / 10))


# ---------------------------------------------------------------- defaults, errors


def test_default_motor_mass_is_the_reflected_rotor():
    assert reflected_screw_mass(1.27e-7, 1e-3) == pytest.approx(5.0138, rel=1e-4)
    plant = TwoMassDrive()
    assert plant.motor_mass_kg == pytest.approx(5.0138, rel=1e-4)
    omega = np.sqrt(plant.rod_stiffness_n_per_m / plant.motor_mass_kg)
    assert omega == pytest.approx(316, rel=0.01)
    assert Simulator(plant=plant).state.size == 20
    assert Simulator().state.size == 8


def test_bad_plant_parameters_name_the_field_and_the_range():
    with pytest.raises(InvalidParameter, match="rod_stiffness_n_per_m"):
        TwoMassDrive(rod_stiffness_n_per_m=0.0)
    with pytest.raises(InvalidParameter, match="friction_n"):
        TwoMassDrive(friction_n=-1.0)
    with pytest.raises(InvalidParameter, match="stiction_ratio"):
        TwoMassDrive(stiction_ratio=0.5)
    with pytest.raises(InvalidParameter, match="seed"):
        DirectDrive(seed=-1)
    with pytest.raises(InvalidParameter, match="plant = 'belt'"):
        make_plant("belt")
    with pytest.raises(InvalidParameter, match="friction_n.*one of.*force_per_volt"):
        make_plant("direct", {"friction_n": "2"})  # no motor state: no friction
    with pytest.raises(InvalidParameter, match="backlash_m = 'wide'.*a number"):
        make_plant("two_mass", {"backlash_m": "wide"})
    plant = make_plant("two_mass", {"friction_n": "2", "backlash_m": "20e-6", "seed": "3"})
    assert (plant.friction_n, plant.backlash_m, plant.seed) == (2.0, 20e-6, 3)


def test_arm_damping_scale_scales_both_dampers(geometry):
    from vgc_core import dynamics_terms

    v = np.array([0.1, -0.2, 0.3, 0.05])
    full = dynamics_terms(geometry, ArmDynamics(), START, v).bias
    none = dynamics_terms(geometry, ArmDynamics(damping_scale=0.0), START, v).bias
    cut = dynamics_terms(geometry, ArmDynamics(damping_scale=0.01), START, v).bias
    np.testing.assert_allclose(cut - none, 0.01 * (full - none), rtol=1e-9)


# ------------------------------------------------------------ integration accuracy


def test_two_mass_ros2_at_1ms_matches_fine_rk4_open_loop():
    """A step of force rings the lightly damped 50 Hz motor mode: the hardest case."""
    for dyn in (ArmDynamics(), ArmDynamics(damping_scale=0.01)):
        ref = _open_loop(Simulator(dynamics=dyn, plant=TwoMassDrive(), integrator="rk4",
                                   substeps=40), 0.3)  # fmt: skip
        ros2 = _open_loop(Simulator(dynamics=dyn, plant=TwoMassDrive()), 0.3)
        assert np.linalg.norm(ref[:4] - START) > 0.01  # it moved
        assert _tip_gap(ros2, ref) < 100e-6
        assert np.max(np.abs(ros2[8:14] - ref[8:14])) < 40e-6


def test_two_mass_ros2_converges_at_second_order():
    ref = _open_loop(Simulator(plant=TwoMassDrive(), integrator="rk4", substeps=40), 0.2)
    errs = [np.linalg.norm(_open_loop(Simulator(plant=TwoMassDrive(), substeps=s), 0.2) - ref)
            for s in (8, 16, 32)]  # fmt: skip
    assert errs[0] / errs[1] > 3.0 and errs[1] / errs[2] > 3.0


def test_two_mass_closed_loop_matches_rk4(circle_plan):
    """1.5 s of the circle under a stable PID: ROS2 at 1 ms within 30 um of RK4 at 25 us."""
    for dyn in (ArmDynamics(), ArmDynamics(damping_scale=0.01)):
        runs = []
        for sim in (Simulator(dynamics=dyn, plant=TwoMassDrive()),
                    Simulator(dynamics=dyn, plant=TwoMassDrive(), integrator="rk4",
                              substeps=40)):  # fmt: skip
            blocks: list = []
            loop = ControlLoop(sim, _stable_pid(), circle_plan)
            loop.subscribe(blocks.append)
            assert loop.run().status == "completed"
            runs.append(np.concatenate([b.x_actual for b in blocks]))
        assert np.max(np.linalg.norm(runs[0] - runs[1], axis=1)) < 30e-6  # measured 13, 19


def test_holding_voltages_hold_the_two_mass_drive_still():
    sim = Simulator(plant=TwoMassDrive())
    sim.reset(START)
    before = sim.state.copy()
    for _ in range(500):
        sim.advance(sim.holding_voltages(START), 1e-3)
    np.testing.assert_allclose(sim.state, before, atol=1e-10)


# --------------------------------------------------------------------------- energy


def _swinging(sim: Simulator, rng: np.random.Generator) -> None:
    sim.reset(np.array([0.2, -0.15, -0.25, 0.3]), np.array([0.5, -1.0, 2.0, 0.3]))
    sim.state[8:14] += rng.uniform(-2e-4, 2e-4, 6)  # springs stretched
    sim.state[14:20] = rng.uniform(-0.01, 0.01, 6)  # motors moving


def test_two_mass_energy_is_conserved_without_damping_and_input(rng):
    dyn = ArmDynamics(damping_scale=0.0)
    plant = TwoMassDrive(motor_damping_ns_per_m=0.0)
    sim = Simulator(G, dyn, plant, integrator="rk4", substeps=40)
    _swinging(sim, rng)
    e0 = total_energy(G, dyn, plant, sim.state)
    start = sim.state.copy()
    energies = []
    for _ in range(1000):  # 1 s
        sim.advance(np.zeros(6), 1e-3)
        energies.append(total_energy(G, dyn, plant, sim.state))
    assert np.max(np.abs(sim.state[:4] - start[:4])) > 0.05  # it swung
    drift = np.max(np.abs(np.array(energies) - e0))
    assert drift < 1e-8 * abs(e0) + 1e-9


def test_two_mass_energy_decays_with_damping(rng):
    dyn = ArmDynamics(damping_scale=0.01)
    plant = TwoMassDrive()
    sim = Simulator(G, dyn, plant)
    _swinging(sim, rng)
    energies = [total_energy(G, dyn, plant, sim.state)]
    for _ in range(1000):
        sim.advance(np.zeros(6), 1e-3)
        energies.append(total_energy(G, dyn, plant, sim.state))
    assert np.all(np.diff(energies) <= 1e-12)
    assert energies[-1] < energies[0]


# ------------------------------------------------------------------- non-idealities


def test_friction_holds_a_motor_below_breakaway_and_lets_it_go_above():
    plant = TwoMassDrive(friction_n=5.0, stiction_ratio=1.2)  # breakaway 6 N
    for extra_n, moves in ((5.9, False), (6.1, True)):
        sim = Simulator(plant=plant)
        sim.reset(START)
        before = sim.state.copy()
        volts = sim.holding_voltages(START)
        volts[2] += extra_n / plant.force_per_volt
        for _ in range(500):
            sim.advance(volts, 1e-3)
        if moves:
            assert sim.state[8 + 2] - before[8 + 2] > 1e-6
        else:
            np.testing.assert_array_equal(sim.state[8:20], before[8:20])  # not a nm of creep


def test_friction_stops_a_coasting_motor_for_good():
    plant = TwoMassDrive(friction_n=20.0, motor_damping_ns_per_m=0.0)
    sim = Simulator(plant=plant)
    sim.reset(START)
    sim.state[14:20] = 0.002  # coasting at 2 mm/s
    for _ in range(300):
        sim.advance(sim.holding_voltages(START), 1e-3)
    stopped = sim.state.copy()
    assert np.all(stopped[14:20] == 0.0)
    for _ in range(200):
        sim.advance(sim.holding_voltages(START), 1e-3)
    np.testing.assert_array_equal(sim.state[8:20], stopped[8:20])


def test_backlash_dead_band_carries_no_force():
    no_gravity = ArmDynamics(gravity_m_per_s2=0.0)
    plant = TwoMassDrive(backlash_m=40e-6)
    straight = np.zeros(4)
    for offset, arm_moves in ((15e-6, False), (-19e-6, False), (30e-6, True)):
        sim = Simulator(dynamics=no_gravity, plant=plant)
        sim.reset(straight)
        np.testing.assert_allclose(sim.state[8:14], rod_lengths(G, straight))
        sim.state[8 + 1] += offset  # one motor moved inside / beyond the half band
        for _ in range(100):
            sim.advance(np.zeros(6), 1e-3)
        moved = np.max(np.abs(sim.state[:4]))
        assert (moved > 1e-7) == arm_moves, (offset, moved)
        if not arm_moves:
            assert moved == 0.0


def test_encoder_quantisation_is_what_the_servo_sees(circle_plan):
    for plant in (DirectDrive(encoder_counts_per_m=1e5), TwoMassDrive(encoder_counts_per_m=1e5)):
        blocks: list = []
        loop = ControlLoop(Simulator(plant=plant), _stable_pid(), circle_plan)
        loop.subscribe(blocks.append)
        loop.run()
        rods = np.concatenate([b.rods_actual for b in blocks])
        counts = rods * 1e5
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
        truth = np.array([rod_lengths(G, c) for c in np.concatenate([b.config for b in blocks])])
        gap = np.abs(rods - truth)
        if isinstance(plant, DirectDrive):
            assert gap.max() <= 0.5e-5 + 1e-12  # half a count
        else:
            assert gap.max() < 2e-3  # encoder on the motor side: + spring stretch


def test_disturbance_is_seeded_sinusoidal_and_reaches_the_arm():
    plant = DirectDrive(disturbance_n=3.0, disturbance_hz=5.0, seed=7)
    t = np.linspace(0.0, 1.0, 4001)
    d = np.array([disturbance_forces(plant, x) for x in t])
    np.testing.assert_allclose(np.max(np.abs(d), axis=0), 3.0, rtol=1e-3)
    np.testing.assert_allclose(d[800], d[0], atol=1e-9)  # period 0.2 s
    other = DirectDrive(disturbance_n=3.0, disturbance_hz=5.0, seed=8)
    assert not np.allclose(disturbance_forces(other, 0.1), disturbance_forces(plant, 0.1))
    # The arm feels it (held still otherwise), and the same seed gives the same run.
    for p in (plant, TwoMassDrive(disturbance_n=3.0, disturbance_hz=5.0, seed=7)):
        runs = []
        for sim in (Simulator(plant=p), Simulator(plant=p), Simulator(plant=type(p)())):
            sim.reset(START)
            for _ in range(200):
                sim.advance(sim.holding_voltages(START), 1e-3)
            runs.append(sim.state.copy())
        np.testing.assert_array_equal(runs[0], runs[1])  # deterministic
        assert np.max(np.abs(runs[0][:4] - runs[2][:4])) > 1e-7


def test_tip_noise_reaches_only_the_task_servo_and_is_deterministic(circle_plan):
    def run(plant, source):
        c = _stable_pid()
        ctl = Controller(c.gains, ServoSettings(error_source=source))
        blocks: list = []
        loop = ControlLoop(Simulator(plant=plant), ctl, circle_plan)
        loop.subscribe(blocks.append)
        loop.run()
        return np.concatenate([b.voltage for b in blocks])

    noisy = DirectDrive(tip_noise_m=1e-4, seed=1)
    np.testing.assert_array_equal(run(noisy, "encoder"), run(DirectDrive(), "encoder"))
    a, b = run(noisy, "task"), run(noisy, "task")
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(DirectDrive(tip_noise_m=1e-4, seed=2), "task"))
    assert not np.array_equal(a, run(DirectDrive(), "task"))


def test_tip_noise_generator_is_standard_normal():
    from numba import njit

    from vgc_core.integrators import _gauss

    @njit
    def draw(n):
        out = np.empty(n)
        for k in range(n):
            out[k] = _gauss(5, k, k % 3)
        return out

    x = draw(200_000)
    assert abs(x.mean()) < 0.01 and abs(x.std() - 1.0) < 0.01
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 0.01


# --------------------------------------------------------------------- plumbing


@pytest.mark.parametrize(
    "plant",
    [
        TwoMassDrive(),
        TwoMassDrive(
            friction_n=3.0,
            backlash_m=20e-6,
            encoder_counts_per_m=2e6,
            disturbance_n=2.0,
            tip_noise_m=1e-4,
        ),
    ],  # fmt: skip
    ids=["two_mass", "two_mass_nonideal"],
)
def test_batched_scores_equal_single_runs_for_every_plant(plant, circle_plan):
    controllers = [_stable_pid(), Controller(PIDGains(kp=30.0, ki=3.0, kd=0.3))]
    sim = Simulator(plant=plant)
    scores = batch_scores(sim, controllers, circle_plan, sample_stride(circle_plan.dt))
    for c, row in zip(controllers, scores, strict=True):
        single = ControlLoop(Simulator(plant=plant), c, circle_plan).run()
        assert row[0] == pytest.approx(single.mean_S, rel=1e-9)
        assert row[1] == pytest.approx(single.rms_error_m, rel=1e-9)
        assert row[3] == 1.0


def test_the_plant_is_described_and_recorded(tmp_path):
    from vgc_core.recording.reader import Recording

    plant = TwoMassDrive(friction_n=2.0)
    sim = Simulator(plant=plant)
    assert sim.describe()["plant"] == plant.to_dict()
    assert sim.describe()["plant"]["kind"] == "two_mass"
    result = run_trial(sim, _stable_pid(), CirclePath(), duration_s=0.2, recordings=tmp_path)
    with Recording.open(result.recording) as rec:
        text = str(rec.metadata)
    assert "two_mass" in text and "friction_n" in text
