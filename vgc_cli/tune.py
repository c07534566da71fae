"""``vgc tune``: the gains with the lowest mean S on a path, for PID, VG or both, found
with the same search and the same evaluation budget."""

from __future__ import annotations

import argparse
import sys

from .choices import PATH_KINDS
from .cluster_options import add_scheduler_option
from .output import fail, print_json
from .plant_options import add_plant_options, plant_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tune", help="find the gains that minimise mean S on a path",
        description="Minimise the mean fluctuation index S over a controller's three gains "
                    "(cross-entropy search in log-gain space around the paper's gains, "
                    "batched simulation). PID and VG always get the same search and budget.",
    )  # fmt: skip
    kinds = [k for k in PATH_KINDS if k != "waypoints"]
    p.add_argument("--path", choices=kinds, default="circle",
                   help="the paper's path of this kind (default circle)")  # fmt: skip
    p.add_argument("--controller", choices=("pid", "vg", "both"), default="both",
                   help="which servo to tune (default both, with one budget each)")  # fmt: skip
    p.add_argument("--budget", type=int, default=200, help="simulated trials per controller")
    p.add_argument("--duration", type=float, help="trial length, s (default per path)")
    p.add_argument("--rate", type=float, default=1000.0, help="control rate, Hz (1000)")
    p.add_argument("--max-rms-error", type=float, metavar="M",
                   help="only gains with an RMS error of at most M metres count")  # fmt: skip
    p.add_argument("--span", type=float, default=1.5, metavar="DECADES",
                   help="search the paper's gains x 10^(+-DECADES) (default 1.5)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="search seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON line")
    add_plant_options(p)
    add_scheduler_option(p, "each generation's batch of trials")
    p.set_defaults(handler=execute)


class _Progress:
    def __init__(self, label: str) -> None:
        self.label = label
        self.tty = sys.stderr.isatty()

    def __call__(self, used: int, budget: int, best: float) -> None:
        text = f"{self.label}: {used}/{budget} trials, best mean S {best:.4g} m²"
        if self.tty:
            sys.stderr.write("\r" + text)
        elif used == budget:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()

    def close(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def execute(args: argparse.Namespace) -> int:
    from vgc_core import InvalidParameter, Simulator, UnreachablePath
    from vgc_core.cluster import ClusterError, connect
    from vgc_core.tuning import tune

    controllers = ("pid", "vg") if args.controller == "both" else (args.controller,)
    results = {}
    try:
        plant, dynamics = plant_from_args(args)
        sim = Simulator(dynamics=dynamics, plant=plant)
        with connect(args.scheduler):  # one connection for both controllers
            for controller in controllers:
                progress = _Progress(f"tuning {controller.upper()} on the {args.path}")
                try:
                    results[controller] = tune(
                        args.path, controller, args.budget, duration_s=args.duration,
                        rate_hz=args.rate, max_rms_error_m=args.max_rms_error, seed=args.seed,
                        span_decades=args.span, simulator=sim, progress=progress,
                        scheduler=args.scheduler,
                    )  # fmt: skip
                finally:
                    progress.close()
    except (InvalidParameter, UnreachablePath, ClusterError) as err:
        return fail(str(err))
    if args.json:
        print_json({c: r.to_dict() for c, r in results.items()})
        return 0
    for c, r in results.items():
        gains = ", ".join(f"{k} = {v:.4g}" for k, v in r.gains.items())
        start = ", ".join(f"{k} = {v:g}" for k, v in r.start_gains.items())
        s = "no gain set qualified" if r.mean_S is None else f"mean S {r.mean_S:.4g} m²"
        rms = "" if r.rms_error_m is None else f", RMS error {r.rms_error_m * 1000:.3f} mm"
        was = "diverged" if r.start_mean_S is None else f"{r.start_mean_S:.4g} m²"
        print(
            f"{c.upper()} on the {r.path_kind}: {gains}; {s}{rms}; "
            f"{r.evaluations} of {r.budget} trials (the paper's {start}: mean S {was})"
        )
        if r.at_bounds:
            print(f"  note: {', '.join(r.at_bounds)} ended at the edge of the search range "
                  f"(the paper's value x 10^±{r.span_decades:g}): the optimum may lie beyond "
                  "(try a larger --span)")  # fmt: skip
    return 0
