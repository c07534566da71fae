"""Actuator models ("plants") between the servo's voltages and the rods' forces.

The paper treats the motor as a proportional element from voltage u to rod force f
(Sec. 3.3.1: "its bandwidth is much higher than that of the continuum robot"). That
is ``DirectDrive``, the default. The interface is deliberately small: a plant is a
frozen parameter object with a ``kind`` code and ``packed()`` array that the compiled
integrator reads, and the number of extra state variables it adds (none here), so
the reproduction study can add actuator models beside this one without forking the
simulator.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .errors import InvalidParameter

__all__ = ["DirectDrive", "Plant", "PLANT_KINDS"]

# Packed layout: [kind, parameters...]
P_KIND = 0
P_FORCE_PER_VOLT = 1
P_FORCE_LIMIT = 2
P_SIZE = 8

KIND_DIRECT = 0.0


@dataclass(frozen=True)
class DirectDrive:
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
        for name, value in asdict(self).items():
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise InvalidParameter(name, value, "a finite number > 0")

    def packed(self) -> np.ndarray:
        p = np.zeros(P_SIZE)
        p[P_KIND] = KIND_DIRECT
        p[P_FORCE_PER_VOLT] = self.force_per_volt
        p[P_FORCE_LIMIT] = self.force_limit_n
        return p

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, **asdict(self)}


Plant = DirectDrive
"""Every plant model the simulator accepts (a union as more are added)."""

PLANT_KINDS = {"direct": DirectDrive}
