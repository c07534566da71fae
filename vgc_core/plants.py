"""Actuator models ("plants") between the servo's voltages and the rods' forces.

The paper treats the motor as a proportional element from voltage u to rod force f
(Sec. 3.3.1: "its bandwidth is much higher than that of the continuum robot"). That
is ``DirectDrive``, the default. ``TwoMassDrive`` questions that assumption: each rod
is driven by a motor-side mass (rotor inertia reflected through a lead screw) through
an axial spring, and the encoder sits on the motor side, as on a real rod drive.

A plant is a frozen parameter object with a ``kind``, the number of state variables
it adds to the arm's eight (``extra_states``) and a ``packed()`` float array that the
compiled integrator and closed loop read, so the reproduction study (issue 3) selects
an actuator model without forking the simulator. Both plants carry the same optional
non-idealities (``NonIdeal`` fields, all off by default): a rod-side disturbance force,
encoder quantisation and tip-sensor noise; the two-mass drive adds Coulomb friction
with stiction and backlash on its screw. Every default below is either the paper's
model or a documented typical value (docs/model.md); none is fitted to a result.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from .dynamics import ArmDynamics, mechanical_energy
from .errors import InvalidParameter
from .geometry import Geometry
from .kinematics import rod_lengths

__all__ = [
    "DirectDrive",
    "TwoMassDrive",
    "Noise",
    "TYPICAL_NOISE",
    "Plant",
    "PLANT_KINDS",
    "make_plant",
    "reflected_screw_mass",
    "disturbance_forces",
    "total_energy",
]

# Packed layout: [kind, parameters...] (read by integrators.py and the simulator)
P_KIND = 0
P_FORCE_PER_VOLT = 1
P_FORCE_LIMIT = 2
P_MOTOR_MASS = 3
P_MOTOR_DAMPING = 4
P_ROD_STIFFNESS = 5
P_FRICTION = 6
P_STICTION = 7
P_BACKLASH = 8
P_COUNTS_PER_M = 9
P_DIST_AMPLITUDE = 10
P_DIST_FREQUENCY = 11
P_TIP_NOISE = 12
P_SEED = 13
P_DIST_PHASE = 14  # 6 phases, rad
P_SIZE = 20

KIND_DIRECT = 0.0
KIND_TWO_MASS = 1.0


def reflected_screw_mass(rotor_inertia_kgm2: float, lead_m: float) -> float:
    """Translational mass (kg) of a rotor seen through a lead screw: J (2 pi / lead)^2.

    The kinetic energy 1/2 J omega^2 with omega = 2 pi v / lead is 1/2 m v^2.
    """
    return rotor_inertia_kgm2 * (2.0 * math.pi / lead_m) ** 2


ROTOR_INERTIA_KGM2 = 1.27e-7
"""Default rotor inertia: a small (~20 W class) DC motor's datasheet value, kg m^2."""
SCREW_LEAD_M = 1.0e-3
"""Default lead screw lead, m per revolution."""


def _positive(name: str, value: object) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not (math.isfinite(value) and value > 0)
    ):
        raise InvalidParameter(name, value, "a finite number > 0")


def _non_negative(name: str, value: object) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not (math.isfinite(value) and value >= 0)
    ):
        raise InvalidParameter(name, value, "a finite number >= 0 (0 switches it off)")


@dataclass(frozen=True, kw_only=True)
class NonIdeal:
    """Non-idealities both plants can have. Each is off at its default 0.

    The values in the field docs are *typical* magnitudes to try (docs/model.md says
    where they come from); none is on unless asked for.
    """

    disturbance_n: float = 0.0
    """Amplitude of a sinusoidal force on each rod, at the arm side, N (typical: 1-5 N
    of cable drag or an operator's touch). Independent of the servo and of |Lambda|."""
    disturbance_hz: float = 2.0
    """Its frequency, Hz (default 2 Hz: near the arm's first mode, see docs)."""
    encoder_counts_per_m: float = 0.0
    """Encoder resolution, counts per metre of rod travel; the servo sees the rod
    length rounded to a count (0 = ideal). Typical: 2048 counts/rev on a 1 mm lead
    screw = 2.048e6 counts/m."""
    tip_noise_m: float = 0.0
    """Standard deviation of Gaussian noise on the tip position the servo sees, m
    (typical optical tracker: 1e-4 m). Only the ``task`` error source uses the tip."""
    seed: int = 0
    """Seed of the disturbance phases and the tip noise (runs are deterministic)."""

    def _check_non_ideal(self) -> None:
        for name in ("disturbance_n", "encoder_counts_per_m", "tip_noise_m"):
            _non_negative(name, getattr(self, name))
        _positive("disturbance_hz", self.disturbance_hz)
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, int)
            or not (0 <= self.seed < 2**31)
        ):
            raise InvalidParameter("seed", self.seed, "an integer from 0 to 2**31 - 1")

    def _pack_non_ideal(self, p: np.ndarray) -> None:
        p[P_DIST_AMPLITUDE] = self.disturbance_n
        p[P_DIST_FREQUENCY] = self.disturbance_hz
        p[P_COUNTS_PER_M] = self.encoder_counts_per_m
        p[P_TIP_NOISE] = self.tip_noise_m
        p[P_SEED] = float(self.seed)
        # One phase per rod from the seed, so the six disturbances are not in step.
        phases = np.random.default_rng(self.seed).uniform(0.0, 2.0 * math.pi, 6)
        p[P_DIST_PHASE : P_DIST_PHASE + 6] = phases


@dataclass(frozen=True)
class DirectDrive(NonIdeal):
    """Force proportional to voltage, saturated: f = clip(K_m u, -f_max, f_max).

    The paper gives neither the motor constant nor a force limit; both defaults
    are documented choices (docs/model.md), not fits to any result of the paper.
    K_m = 1e4 N/V puts the paper's Table 2 gains in a working range on our
    Table-1 arm: the servo's rod stiffness kp K_m (about 2e6 N/m) then dominates
    the arm's own stiffness at a rod (n k / r^2, about 5e4 N/m), so the arm follows
    its rods within millimetres on the paper's paths, and kd K_m (about 2e4 N s/m)
    stays below the derivative-chatter limit of a 1 kHz servo (twice as much,
    K_m = 2e4 N/V, makes Table 2's PID unstable). 500 N is above every rod force
    those paths need with Table 2's gains (at most about 300 N, set by Table 1's
    large dampers) and bounds what an unstable gain set can do.
    """

    force_per_volt: float = 1.0e4
    """Motor constant K_m, N/V."""
    force_limit_n: float = 500.0
    """Largest rod force the drive delivers, N."""

    kind = "direct"
    extra_states = 0

    def __post_init__(self) -> None:
        _positive("force_per_volt", self.force_per_volt)
        _positive("force_limit_n", self.force_limit_n)
        self._check_non_ideal()

    def packed(self) -> np.ndarray:
        p = np.zeros(P_SIZE)
        p[P_KIND] = KIND_DIRECT
        p[P_FORCE_PER_VOLT] = self.force_per_volt
        p[P_FORCE_LIMIT] = self.force_limit_n
        self._pack_non_ideal(p)
        return p

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, **asdict(self)}


@dataclass(frozen=True)
class TwoMassDrive(NonIdeal):
    """Per rod a motor-side mass driving the rod through an axial spring.

    For rod j (y_j the motor-side position in rod-length coordinates, measured by
    the encoder; l_j(psi) the rod length at the arm)::

        m_m y_j'' = clip(K_m u_j) - b_m y_j' - f_j - friction_j
        f_j = k_rod dz(y_j - l_j(psi), w/2)             (rod force on the arm)
        M(psi) psi'' + bias = J_lpsi^T (f + disturbance)

    dz is the dead zone of the backlash (identity when w = 0). A positive f pushes
    the rod longer, as a positive DirectDrive force does. Friction is Coulomb with
    stiction, in a stick/slip (Karnopp-type) form: a motor at rest stays exactly at
    rest while the net force on it is at most the breakaway force; moving, it feels
    ``friction_n`` against its velocity (docs/model.md says why not a smooth law).

    Defaults: m_m is a 1.27e-7 kg m^2 rotor through a 1 mm lead screw,
    J (2 pi/lead)^2 = 5.01 kg; b_m = 20 N s/m (viscous loss of motor and screw);
    k_rod = 5e5 N/m (a ~1 mm steel rod of ~0.5 m in tension with its screw nut and
    bearings in series); k_rod/m_m gives the motor-side mode near 316 rad/s (50 Hz).
    K_m and the force limit are DirectDrive's. Typical values, not fits.
    """

    force_per_volt: float = 1.0e4
    """Motor force constant K_m (through the screw), N/V."""
    force_limit_n: float = 500.0
    """Largest motor force, N."""
    motor_mass_kg: float = reflected_screw_mass(ROTOR_INERTIA_KGM2, SCREW_LEAD_M)
    """Reflected motor-side mass m_m, kg (default 5.01 kg, see above)."""
    motor_damping_ns_per_m: float = 20.0
    """Motor-side viscous damping b_m, N s/m."""
    rod_stiffness_n_per_m: float = 5.0e5
    """Axial stiffness k_rod between motor and rod end, N/m."""
    friction_n: float = 0.0
    """Kinetic Coulomb friction of motor and screw, N (typical: 2-10 N on a small
    ball or lead screw; 0 = off)."""
    stiction_ratio: float = 1.0
    """Breakaway force / ``friction_n`` (>= 1; typical 1.2-1.5 for stick-slip)."""
    backlash_m: float = 0.0
    """Total width w of the dead band between screw and rod spring, m (typical:
    10-50 um for a non-preloaded nut; 0 = off)."""

    kind = "two_mass"
    extra_states = 12

    def __post_init__(self) -> None:
        for name in ("force_per_volt", "force_limit_n", "motor_mass_kg",
                     "rod_stiffness_n_per_m"):  # fmt: skip
            _positive(name, getattr(self, name))
        for name in ("motor_damping_ns_per_m", "friction_n", "backlash_m"):
            _non_negative(name, getattr(self, name))
        if (
            isinstance(self.stiction_ratio, bool)
            or not isinstance(self.stiction_ratio, (int, float))
            or not (math.isfinite(self.stiction_ratio) and 1.0 <= self.stiction_ratio <= 10.0)
        ):
            raise InvalidParameter("stiction_ratio", self.stiction_ratio, "a number from 1 to 10")
        if self.backlash_m > 1e-2:
            raise InvalidParameter("backlash_m", self.backlash_m, "a dead band from 0 to 0.01 m")
        self._check_non_ideal()

    def packed(self) -> np.ndarray:
        p = np.zeros(P_SIZE)
        p[P_KIND] = KIND_TWO_MASS
        p[P_FORCE_PER_VOLT] = self.force_per_volt
        p[P_FORCE_LIMIT] = self.force_limit_n
        p[P_MOTOR_MASS] = self.motor_mass_kg
        p[P_MOTOR_DAMPING] = self.motor_damping_ns_per_m
        p[P_ROD_STIFFNESS] = self.rod_stiffness_n_per_m
        p[P_FRICTION] = self.friction_n
        p[P_STICTION] = self.friction_n * self.stiction_ratio
        p[P_BACKLASH] = self.backlash_m
        self._pack_non_ideal(p)
        return p

    def motor_offset(self, forces: np.ndarray) -> np.ndarray:
        """y - l (m) at which the spring (with its dead band) carries ``forces`` (N)."""
        f = np.asarray(forces, dtype=float)
        return f / self.rod_stiffness_n_per_m + 0.5 * self.backlash_m * np.sign(f)

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, **asdict(self)}


Plant = DirectDrive | TwoMassDrive


@dataclass(frozen=True, kw_only=True)
class Noise(NonIdeal):
    """One trial's non-idealities on the simulator, in place of the plant's own.

    An experiment gives every trial one, seeded per repeat, so that repeats of one
    condition differ as runs on a real arm do (a disturbance with its own phases, tip
    noise, encoder counts) while the conditions of one repeat share the same draw.
    The values are the plant's (``NonIdeal``): each field replaces the plant's.
    """

    def __post_init__(self) -> None:
        self._check_non_ideal()

    def applied_to(self, plant: Plant) -> Plant:
        """``plant`` with these non-idealities instead of its own."""
        return dataclasses.replace(plant, **asdict(self))

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


TYPICAL_NOISE = Noise(disturbance_n=1.0, tip_noise_m=1.0e-4, encoder_counts_per_m=2.048e6)
"""The typical magnitudes of ``NonIdeal``'s field docs: 1 N at 2 Hz on each rod, 0.1 mm
tip noise, 2048 counts per mm of rod. An experiment's ``noise = "typical"``."""
"""Every plant model the simulator accepts."""

PLANT_KINDS: dict[str, type[DirectDrive] | type[TwoMassDrive]] = {
    "direct": DirectDrive,
    "two_mass": TwoMassDrive,
}


def make_plant(kind: str, options: dict[str, object] | None = None) -> Plant:
    """The plant ``kind`` with ``options`` (field -> value; strings are parsed).

    For command lines and request bodies: an unknown kind or field, or a value of
    the wrong type, raises InvalidParameter naming it and what is allowed.
    """
    if kind not in PLANT_KINDS:
        raise InvalidParameter("plant", kind, " or ".join(PLANT_KINDS))
    cls = PLANT_KINDS[kind]
    types = {f.name: f.type for f in fields(cls)}
    values: dict[str, object] = {}
    for name, raw in (options or {}).items():
        if name not in types:
            raise InvalidParameter("plant option", name, f"one of {', '.join(types)} for {kind}")
        want_int = types[name] in (int, "int")
        if isinstance(raw, str):
            try:
                values[name] = int(raw) if want_int else float(raw)
            except ValueError:
                kind_word = "an integer" if want_int else "a number"
                raise InvalidParameter(name, raw, kind_word) from None
        else:
            values[name] = raw
    return cls(**values)  # type: ignore[arg-type]


def disturbance_forces(plant: Plant, t: float) -> np.ndarray:
    """The rod-side disturbance forces (N, 6) of ``plant`` at time ``t`` (s).

    The same law the compiled integrator evaluates: A sin(2 pi f t + phi_j), with
    the six phases drawn once from the plant's seed.
    """
    p = plant.packed()
    phases = p[P_DIST_PHASE : P_DIST_PHASE + 6]
    return p[P_DIST_AMPLITUDE] * np.sin(2.0 * math.pi * p[P_DIST_FREQUENCY] * t + phases)


def total_energy(geometry: Geometry, dynamics: ArmDynamics, plant: Plant, state: object) -> float:
    """Arm energy (kinetic, gravity, torsion springs) plus the drive's own (J).

    For the two-mass drive that adds the motors' kinetic energy 1/2 m_m y_dot^2 and
    the rod springs' 1/2 k_rod dz(y - l)^2; the direct drive stores none.
    """
    s = np.asarray(state, dtype=float)
    energy = mechanical_energy(geometry, dynamics, s[0:4], s[4:8])
    if isinstance(plant, TwoMassDrive):
        stretch = s[8:14] - rod_lengths(geometry, s[0:4])
        half = 0.5 * plant.backlash_m
        engaged = np.sign(stretch) * np.maximum(np.abs(stretch) - half, 0.0)
        energy += 0.5 * plant.motor_mass_kg * float(s[14:20] @ s[14:20])
        energy += 0.5 * plant.rod_stiffness_n_per_m * float(engaged @ engaged)
    return float(energy)
