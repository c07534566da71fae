"""The simulated plant's options shared by `vgc run` and `vgc tune`.

``--plant direct|two_mass`` picks the actuator model, ``--plant-option NAME=VALUE``
(repeatable) sets any of its fields (docs/model.md lists them with their units),
``--arm-damping-scale`` scales Table 1's dampers and ``--arm-damping-per`` says whether
they act once per coordinate (the paper's Eq. 16, default) or once per platform. Errors
name the field and what is allowed (vgc_core.make_plant and ArmDynamics check).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, TypedDict

from . import choices

if TYPE_CHECKING:  # vgc_core is imported when options are used, not to print --help
    from vgc_core import ArmDynamics
    from vgc_core.plants import Plant


class SimulatedPlant(TypedDict, total=False):
    """The keyword arguments that choose the simulated robot's models (none: defaults)."""

    plant: Plant
    dynamics: ArmDynamics


def add_plant_options(p: argparse.ArgumentParser) -> None:
    """--plant, --plant-option, --arm-damping-scale, --arm-damping-per."""
    g = p.add_argument_group("simulated plant (docs/model.md)")
    g.add_argument("--plant", choices=choices.PLANT_KINDS, default="direct",
                   help="actuator model: direct (the paper's, default) or two_mass")  # fmt: skip
    names = ", ".join(choices.PLANT_OPTIONS)
    g.add_argument("--plant-option", action="append", default=[], metavar="NAME=VALUE",
                   help=f"a plant field, repeatable; one of: {names}")  # fmt: skip
    g.add_argument("--arm-damping-scale", type=float, default=1.0, metavar="S",
                   help="factor on Table 1's arm dampers (default 1)")  # fmt: skip
    g.add_argument("--arm-damping-per", choices=choices.DAMPING_PER, default="coordinate",
                   help="Table 1's dampers act once per coordinate (the paper's Eq. 16, "
                        "default) or once per platform (n c, like the springs)")  # fmt: skip


def plant_from_args(args: argparse.Namespace) -> tuple[Plant, ArmDynamics]:
    """The plant and arm dynamics the options describe (InvalidParameter on bad ones)."""
    from vgc_core import ArmDynamics, InvalidParameter, make_plant

    options: dict[str, object] = {}
    for item in args.plant_option:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise InvalidParameter("--plant-option", item, "NAME=VALUE, e.g. friction_n=2")
        options[name.strip()] = value.strip()
    plant = make_plant(args.plant, options)
    dynamics = ArmDynamics(damping_scale=args.arm_damping_scale,
                           damping_per=args.arm_damping_per)  # fmt: skip
    return plant, dynamics


def is_default(plant: Plant, dynamics: ArmDynamics) -> bool:
    """True when the options leave the paper's plant and Table 1 unchanged."""
    from vgc_core import ArmDynamics
    from vgc_core.plants import PLANT_KINDS

    return plant == PLANT_KINDS["direct"]() and dynamics == ArmDynamics()
