"""``vgc compare A B``: the paper's comparison (Figs. 8, 9, 11) of two recordings."""

from __future__ import annotations

import argparse

from vgc_core import NotARecording
from vgc_core.recording import compare_recordings, comparison_figure

from .output import fail, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="compare two recordings",
        description="Compare recording B with recording A: mean S, tracking errors, |Lambda|, "
        "kp, kd, and the percentage by which B reduces mean S relative to A.",
    )  # fmt: skip
    p.add_argument("a", help="recording A (the reference, e.g. the PID trial)")
    p.add_argument("b", help="recording B (e.g. the VG trial)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="PNG", help="write the figure (paper's Fig. 8/9/11 layout)")
    p.set_defaults(handler=execute)


def execute(args: argparse.Namespace) -> int:
    try:
        comparison = compare_recordings(args.a, args.b)
    except NotARecording as err:
        return fail(str(err))
    except ValueError as err:
        return fail(str(err))
    if args.plot:
        comparison_figure(comparison, args.plot)
    if args.json:
        print_json(comparison.to_dict() | ({"plot": args.plot} if args.plot else {}))
        return 0
    a, b = comparison.a, comparison.b
    red = comparison.mean_S_reduction_percent
    for tag, s in (("A", a), ("B", b)):
        mean = "-" if s.mean_S is None else f"{s.mean_S:.4g} m^2"
        lam = f"{s.lambda_norm.min:.3g}..{s.lambda_norm.max:.3g}"
        print(
            f"{tag}: {s.controller.upper():<3} {s.name}  mean S {mean}  "
            f"RMS {s.rms_error_m * 1e3:.3f} mm  max {s.max_error_m * 1e3:.3f} mm  |Lambda| {lam}  "
            f"kp {s.kp.min:.4g}..{s.kp.max:.4g}  kd {s.kd.min:.4g}..{s.kd.max:.4g}"
        )
    if red is not None:
        print(f"B reduces mean S by {red:.1f}% relative to A (aligned on {comparison.aligned_on})")
    if args.plot:
        print(f"figure: {args.plot}")
    return 0
