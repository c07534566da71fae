"""``vgc run``: one trial, headless, with the paper's gains unless told otherwise."""

from __future__ import annotations

import argparse
import sys

from vgc_core import (
    CirclePath,
    Controller,
    InvalidParameter,
    LinePath,
    PIDGains,
    RecordingWriteError,
    ServoSettings,
    Simulator,
    StepPath,
    VGGains,
    default_path,
    load_waypoints_csv,
    run_trial,
)
from vgc_core.controllers import ERROR_SOURCES
from vgc_core.defaults import DEFAULT_DURATION_S, paper_gains
from vgc_core.paths import PATH_KINDS, Path
from vgc_core.sensitivity import direction_vector

from .output import fail, print_json
from .progress import ProgressBar

EXIT_OK = 0
EXIT_ABORTED = 1
EXIT_BAD_INPUT = 2
EXIT_REJECTED = 3


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run one trial",
        description=(
            "Run one trial on the simulated robot. Gains default to the paper's "
            "(Table 2) for the chosen path."
        ),
    )
    p.add_argument(
        "--path", choices=PATH_KINDS, default="circle", help="desired path (default circle)"
    )
    p.add_argument("--controller", choices=("pid", "vg"), default="vg", help="servo (default vg)")
    g = p.add_argument_group("gains (default: the paper's for the path)")
    g.add_argument("--kp", type=float, help="PID proportional gain, V/m")
    g.add_argument("--ki", type=float, help="integral gain (PID and VG), V/(m s)")
    g.add_argument("--kd", type=float, help="PID derivative gain, V/(m/s)")
    g.add_argument("--k1", type=float, help="VG: kp = k1/|Lambda|, V/m")
    g.add_argument("--k2", type=float, help="VG: kd = k2*|Lambda|, V/(m/s)")
    p.add_argument("--duration", type=float, help="trial length, s (default per path)")
    p.add_argument("--rate", type=float, default=1000.0, help="control rate, Hz (default 1000)")
    p.add_argument(
        "--error-source", choices=ERROR_SOURCES, default="encoder",
        help="servo error: encoder rod lengths (default) or tip error through Eq. 4",
    )  # fmt: skip
    s = p.add_argument_group("path options")
    s.add_argument("--waypoints", metavar="CSV", help="waypoints file (x,y,z or t,x,y,z in m, s)")
    s.add_argument(
        "--start", nargs=4, type=float, metavar=("A1", "B1", "A2", "B2"),
        help="start configuration, rad (step, line, circle)",
    )  # fmt: skip
    s.add_argument("--end", nargs=4, type=float, metavar=("A1", "B1", "A2", "B2"),
                   help="end configuration of the line, rad")  # fmt: skip
    s.add_argument("--radius", type=float, help="circle radius, m (default 0.08)")
    s.add_argument("--step-direction", default="x", help="step: x, y, z or 'dx,dy,dz' (default x)")
    s.add_argument(
        "--step-distance", type=float, default=0.01, help="step length, m (default 0.01)"
    )
    p.add_argument(
        "--recordings", default="recordings", metavar="DIR",
        help="folder the trial is recorded into (default ./recordings)",
    )  # fmt: skip
    p.add_argument("--no-record", action="store_true", help="do not record this trial")
    p.add_argument(
        "--realtime", action="store_true", help="pace the trial to the wall clock (as the robot)"
    )
    p.add_argument(
        "--json", action="store_true", help="print the result as one JSON line on stdout"
    )
    p.set_defaults(handler=execute)


def build_path(args: argparse.Namespace) -> Path:
    """The path the options describe (InvalidParameter on bad values)."""
    kind = args.path
    if args.waypoints and kind != "waypoints":
        raise InvalidParameter("--waypoints", args.waypoints, "only with --path waypoints")
    if kind == "waypoints":
        if not args.waypoints:
            raise InvalidParameter("--waypoints", None, "a CSV file with --path waypoints")
        return load_waypoints_csv(args.waypoints)
    if args.end is not None and kind != "line":
        raise InvalidParameter("--end", args.end, "only with --path line")
    if args.radius is not None and kind != "circle":
        raise InvalidParameter("--radius", args.radius, "only with --path circle")
    if args.start is not None and kind == "spiral":
        raise InvalidParameter(
            "--start", args.start, "step, line or circle (the spiral solves its own)"
        )
    if kind == "step":
        move = direction_vector(args.step_direction) * args.step_distance
        base = StepPath()
        return StepPath(start=tuple(args.start or base.start), displacement_m=tuple(move))
    if kind == "line":
        base = LinePath()
        return LinePath(start=tuple(args.start or base.start), end=tuple(args.end or base.end))
    if kind == "circle":
        base = CirclePath()
        return CirclePath(
            start=tuple(args.start or base.start),
            radius_m=base.radius_m if args.radius is None else args.radius,
        )
    return default_path(kind)


def build_controller(args: argparse.Namespace) -> Controller:
    """PID or VG gains from the options, defaulting to the paper's for the path."""
    paper = paper_gains(args.path, args.controller)
    settings = ServoSettings(error_source=args.error_source)
    if args.controller == "pid":
        for flag in ("k1", "k2"):
            if getattr(args, flag) is not None:
                raise InvalidParameter(
                    f"--{flag}", getattr(args, flag), "VG only; use --kp/--kd with pid"
                )
        assert isinstance(paper, PIDGains)
        gains: PIDGains | VGGains = PIDGains(
            kp=_pick(args.kp, paper.kp), ki=_pick(args.ki, paper.ki), kd=_pick(args.kd, paper.kd)
        )
    else:
        for flag in ("kp", "kd"):
            if getattr(args, flag) is not None:
                raise InvalidParameter(
                    f"--{flag}", getattr(args, flag), "PID only; use --k1/--k2 with vg"
                )
        assert isinstance(paper, VGGains)
        gains = VGGains(
            k1=_pick(args.k1, paper.k1), ki=_pick(args.ki, paper.ki), k2=_pick(args.k2, paper.k2)
        )
    return Controller(gains, settings)


def _pick(value: float | None, default: float) -> float:
    return default if value is None else value


def execute(args: argparse.Namespace) -> int:
    try:
        path = build_path(args)
        controller = build_controller(args)
        duration = args.duration if args.duration is not None else DEFAULT_DURATION_S[args.path]
        backend = Simulator()
    except InvalidParameter as err:
        return fail(_as_flag(str(err)))
    rate_ok = args.rate > 0 and duration > 0  # plan_trial gives the precise refusal
    progress = ProgressBar(
        int(duration * args.rate) if rate_ok else 1, 1.0 / args.rate if rate_ok else 1.0
    )
    try:
        result = run_trial(
            backend, controller, path, rate_hz=args.rate, duration_s=duration,
            subscribers=[progress], realtime=args.realtime,
            recordings=None if args.no_record else args.recordings,
        )  # fmt: skip
    except InvalidParameter as err:
        return fail(_as_flag(str(err)))
    except RecordingWriteError as err:
        return fail(f"{err} (use --recordings DIR to record elsewhere, or --no-record)")
    finally:
        progress.close()
    if args.json:
        print_json(result.to_dict())
    else:
        _print_summary(result)
    if result.status == "rejected":
        sys.stderr.write(f"vgc: rejected: {result.reason}\n")
        return EXIT_REJECTED
    return EXIT_OK if result.status == "completed" else EXIT_ABORTED


_FLAG_NAMES = {"rate_hz": "--rate", "duration_s": "--duration", "radius_m": "--radius"}


def _as_flag(message: str) -> str:
    for name, flag in _FLAG_NAMES.items():
        message = message.replace(f"{name} = ", f"{flag} = ")
    return message


def _print_summary(result) -> None:
    if result.status == "rejected":
        return
    lines = [
        f"status      {result.status} ({result.reason})",
        f"steps       {result.steps} at {result.rate_hz:g} Hz ({result.duration_s:.2f} s)",
        f"mean S      {result.mean_S:.4g} m^2" if result.mean_S is not None else "mean S      -",
        f"RMS error   {result.rms_error_m * 1000:.3f} mm" if result.rms_error_m is not None else "",
        f"max error   {result.max_error_m * 1000:.3f} mm" if result.max_error_m is not None else "",
        f"recording   {result.recording}" if result.recording else "",
    ]
    if result.lambda_norm is not None:
        lam, kp, kd = result.lambda_norm, result.kp, result.kd
        lines += [
            f"|Lambda|    {lam.min:.3g} .. {lam.max:.3g} (mean {lam.mean:.3g})",
            f"kp          {kp.min:.4g} .. {kp.max:.4g} V/m",
            f"kd          {kd.min:.4g} .. {kd.max:.4g} V s/m",
        ]
    print("\n".join(line for line in lines if line))
