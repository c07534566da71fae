"""``vgc sensitivity``: Lambda and |Lambda| (Eq. 8) for a configuration and direction."""

from __future__ import annotations

import argparse

from .output import fail, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sensitivity",
        help="velocity sensitivity at a configuration",
        description="Print the velocity sensitivity Lambda (Eq. 8) and |Lambda|.",
    )
    p.add_argument(
        "--config", nargs=4, type=float, required=True, metavar=("A1", "B1", "A2", "B2"),
        help="configuration [alpha1 beta1 alpha2 beta2] in rad",
    )  # fmt: skip
    p.add_argument(
        "--direction", default="x",
        help="moving direction: x, y, z (optionally -x ...) or 'dx,dy,dz' (default x)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(handler=execute)


def execute(args: argparse.Namespace) -> int:
    from vgc_core import Geometry, InvalidParameter, velocity_sensitivity

    try:
        s = velocity_sensitivity(Geometry(), args.config, args.direction)
    except InvalidParameter as err:
        return fail(str(err))
    if args.json:
        print_json({"config": list(args.config), **s.to_dict()})
    else:
        lam = ", ".join(f"{v:.6g}" for v in s.vector)
        print(f"Lambda = [{lam}]\n|Lambda| = {s.norm:.6g}")
    return 0
