"""The robot's geometry: one frozen, documented parameter object.

The paper (Sec. 2.1, Fig. 1) models each continuum module as a stack of identical
parallel platforms. Each platform is a rigid central strut of height ``h`` fixed to
the disk below it, ending in a universal joint at the centre of the disk above; the
upper disk turns about that joint by the module's two Euler angles, first ``alpha``
about the parent X axis, then ``beta`` about the new Y axis (``Q = Rx(alpha) Ry(beta)``).
Every platform of module ``i`` shares that module's angles, so the configuration is
``psi = [alpha1, beta1, alpha2, beta2]`` (rad).

Three rods per module run through holes on a circle of radius ``rod_radius_m`` on
every disk, 120 degrees apart. Module 1's rods end at module 1's top disk; module 2's
rods are offset by ``module2_rod_phase_rad`` and run through module 1's disks too.
Between two disks a rod is a straight segment, so a rod's length is the sum of its
segment lengths (measured from the base disk).

Argument order across the package is always ``(geometry, psi, ...)``; positions are
metres in the base frame (Z up, the straight arm along +Z), angles radians.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .errors import InvalidParameter

__all__ = ["Geometry", "GEOMETRY_PRESETS", "MODULES", "RODS", "CONFIG_DIM"]

MODULES = 2
"""Number of continuum modules in series (fixed by the paper's robot)."""
RODS = 6
"""Number of driving rods: three per module."""
CONFIG_DIM = 4
"""Length of the configuration vector psi = [alpha1, beta1, alpha2, beta2]."""

# Layout of the packed float array that compiled kernels receive (see Geometry.packed).
G_PLATFORMS = 0  # platforms per module (stored as float)
G_H1 = 1  # strut height of a module-1 platform, m
G_H2 = 2  # strut height of a module-2 platform, m
G_ROD_R = 3  # radius of the rod circle, m
G_PHASE1 = 4  # angle of rod 1 of module 1 from +X, rad
G_PHASE2 = 5  # angle of rod 1 of module 2 from +X, rad
G_TIP = 6  # offset of the tip (gripper centre, tracker) above the top disk, m
G_SIZE = 7


@dataclass(frozen=True)
class Geometry:
    """Kinematic parameters of the two-module, six-rod continuum robot.

    The default follows the paper's prototype where the paper says something
    (two modules, three rods 120 degrees apart, total arm length 870 mm, outer
    diameter 38 mm) and the paper's own simulation where it does not (three
    platforms per module, matching the six lumped masses of its dynamic model).
    The paper gives neither the rod-circle radius nor the module-2 rod offset;
    the defaults here are documented choices (see ``docs/model.md``), not fitted.
    """

    platforms_per_module: int = 3
    """Parallel platforms stacked in each module (the paper's simulation used 3)."""
    module_lengths_m: tuple[float, float] = (0.435, 0.435)
    """Length of module 1 and module 2 along the straight backbone, m (sum 0.87 m)."""
    rod_radius_m: float = 0.015
    """Radius of the circle the rod holes lie on, m (inside the 19 mm outer radius)."""
    module1_rod_phase_rad: float = 0.0
    """Angle of module 1's first rod from the base X axis, rad."""
    module2_rod_phase_rad: float = math.pi / 3.0
    """Angle of module 2's first rod from the base X axis, rad (60 deg: midway)."""
    tip_offset_m: float = 0.0
    """Distance from the top disk's centre to the tip point along the disk normal, m."""

    def __post_init__(self) -> None:
        n = self.platforms_per_module
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 50:
            raise InvalidParameter("platforms_per_module", n, "an integer from 1 to 50")
        if len(self.module_lengths_m) != MODULES:
            raise InvalidParameter(
                "module_lengths_m", self.module_lengths_m, "two lengths, one per module"
            )
        for length in self.module_lengths_m:
            _check_range("module_lengths_m", length, 0.01, 5.0)
        _check_range("rod_radius_m", self.rod_radius_m, 1e-4, 0.5)
        _check_range("module1_rod_phase_rad", self.module1_rod_phase_rad, -7.0, 7.0)
        _check_range("module2_rod_phase_rad", self.module2_rod_phase_rad, -7.0, 7.0)
        _check_range("tip_offset_m", self.tip_offset_m, 0.0, 1.0)
        if n == 1 and self.tip_offset_m == 0.0:
            # With one platform per module and no tip offset, module 2's angles move
            # no mass and no tip: the inertia matrix is singular.
            raise InvalidParameter(
                "platforms_per_module",
                n,
                "at least 2, or a tip_offset_m above 0 with 1 platform per module",
            )

    @property
    def total_length_m(self) -> float:
        """Length of the straight arm from the base disk to the tip, m."""
        return float(sum(self.module_lengths_m)) + self.tip_offset_m

    @property
    def platform_count(self) -> int:
        """Number of moving platforms (= lumped masses of the dynamic model)."""
        return MODULES * self.platforms_per_module

    def strut_height_m(self, module: int) -> float:
        """Height of one platform's strut in ``module`` (0 or 1), m."""
        return self.module_lengths_m[module] / self.platforms_per_module

    def rod_angles_rad(self) -> np.ndarray:
        """Angular position of each of the 6 rods on the disks, rad.

        Rods 0-2 belong to module 1, rods 3-5 to module 2.
        """
        step = 2.0 * math.pi / 3.0
        m1 = [self.module1_rod_phase_rad + j * step for j in range(3)]
        m2 = [self.module2_rod_phase_rad + j * step for j in range(3)]
        return np.array(m1 + m2)

    def packed(self) -> np.ndarray:
        """The parameters as the flat float64 array the compiled kernels take."""
        g = np.zeros(G_SIZE)
        g[G_PLATFORMS] = self.platforms_per_module
        g[G_H1] = self.strut_height_m(0)
        g[G_H2] = self.strut_height_m(1)
        g[G_ROD_R] = self.rod_radius_m
        g[G_PHASE1] = self.module1_rod_phase_rad
        g[G_PHASE2] = self.module2_rod_phase_rad
        g[G_TIP] = self.tip_offset_m
        return g

    def to_dict(self) -> dict[str, object]:
        """Plain JSON-ready dictionary (for recordings and the API)."""
        d = asdict(self)
        d["module_lengths_m"] = list(self.module_lengths_m)
        return d


def _check_range(name: str, value: float, low: float, high: float) -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or not low <= value <= high:
        raise InvalidParameter(name, value, f"a finite number from {low} to {high}")


GEOMETRY_PRESETS: dict[str, Geometry] = {
    "default": Geometry(),
    # Least-squares fit to the paper's quoted tips, |Lambda| values and top-centre bounds
    # (Sec. 3.2, 3.3.2, 3.3.3), Point 2 left out (it is inconsistent with Point 1):
    # n scanned 2..12, total length held at 870 mm, the split and the rod radius fitted.
    # Regenerate with `PYTHONPATH=. python -m vgc_study.geometry_fit` (docs/model.md,
    # "Geometry fitted to the paper's numbers"). A 2.2 mm rod circle is what the paper's
    # |Lambda| magnitudes need in this model, not a measured dimension of the prototype.
    "paper-fit": Geometry(
        platforms_per_module=3,
        module_lengths_m=(0.4118422, 0.4581578),
        rod_radius_m=0.002206914,
    ),
}
"""Named geometries a user can pick (``Simulator(geometry=GEOMETRY_PRESETS[name])``)."""
