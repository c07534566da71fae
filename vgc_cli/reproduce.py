"""``vgc reproduce``: run the reproduction study and write docs/reproduction.md with its
figures (``vgc_study``)."""

from __future__ import annotations

import argparse
import sys
import time

from .cluster_options import add_scheduler_option
from .output import fail


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce", help="regenerate every number and figure of the reproduction study",
        description="Run every experiment of the study (|Λ| maps, small moves, PID vs VG "
                    "tracking with the paper's and with equally tuned gains) and write "
                    "DIR/reproduction.md and DIR/figures/*.png.",
    )  # fmt: skip
    p.add_argument("--quick", action="store_true",
                   help="small grids, short trials, small budgets (a check, < 2 min)")  # fmt: skip
    p.add_argument("--out", default="docs", metavar="DIR", help="output folder (default docs)")
    p.add_argument("--seed", type=int, default=0, help="first tuning / noise seed (default 0)")
    add_scheduler_option(p, "the study's batched trials (the tuning)")
    p.set_defaults(handler=execute)


def _say(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


def execute(args: argparse.Namespace) -> int:
    from vgc_core import InvalidParameter, UnreachablePath
    from vgc_core.cluster import ClusterError
    from vgc_study.report import reproduce

    t0 = time.perf_counter()
    try:
        result = reproduce(args.out, quick=args.quick, seed=args.seed, progress=_say,
                           scheduler=args.scheduler)  # fmt: skip
    except (InvalidParameter, UnreachablePath, ClusterError) as err:
        return fail(str(err))
    _say(f"total {time.perf_counter() - t0:.1f} s")
    print(result.report)
    return 0
