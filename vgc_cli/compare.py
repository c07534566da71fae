"""``vgc compare A B``: the paper's comparison (Figs. 8, 9, 11) of two recordings."""

from __future__ import annotations

import argparse

from .output import fail, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="compare two recordings",
        description="Compare recording B with recording A: mean S and mean S_osc (S with "
        "each window's straight-line trend removed: its oscillation part), tracking errors, "
        "|Lambda|, kp, kd, and the percentages by which B reduces both relative to A.",
    )  # fmt: skip
    p.add_argument("a", help="recording A (the reference, e.g. the PID trial)")
    p.add_argument("b", help="recording B (e.g. the VG trial)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plot", metavar="PNG", help="write the figure (paper's Fig. 8/9/11 layout)")
    p.set_defaults(handler=execute)


def execute(args: argparse.Namespace) -> int:
    from vgc_core import NotARecording
    from vgc_core.recording import compare_recordings, comparison_figure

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
    for tag, s in (("A", a), ("B", b)):
        lam = f"{s.lambda_norm.min:.3g}..{s.lambda_norm.max:.3g}"
        print(
            f"{tag}: {s.controller.upper():<3} {s.name}  mean S {_m2(s.mean_S)}  "
            f"mean S_osc {_m2(s.mean_S_osc)}  RMS {s.rms_error_m * 1e3:.3f} mm  "
            f"max {s.max_error_m * 1e3:.3f} mm  |Lambda| {lam}  "
            f"kp {s.kp.min:.4g}..{s.kp.max:.4g}  kd {s.kd.min:.4g}..{s.kd.max:.4g}"
        )
    for quantity in ("mean S", "mean S_osc"):
        print(f"{comparison.headline(quantity).sentence} (aligned on {comparison.aligned_on})")
    ratio = comparison.gain_ratio
    print("gain ratio B/A: " + "  ".join(
        f"{k} {'-' if r is None else format(r, '.3g')}" for k, r in ratio.items()))  # fmt: skip
    for warning in comparison.warnings:
        print(f"warning: {warning}")
    if args.plot:
        print(f"figure: {args.plot}")
    return 0


def _m2(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g} m^2"
