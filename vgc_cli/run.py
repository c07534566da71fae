"""``vgc run``: one trial, headless, with the paper's gains unless told otherwise."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from .backend_options import add_backend_options
from .choices import ERROR_SOURCES, GEOMETRY_PRESETS, PATH_KINDS, VG_GAIN_RULES
from .output import fail, print_json
from .plant_options import SimulatedPlant, add_plant_options, is_default, plant_from_args

if TYPE_CHECKING:  # vgc_core (numba, the kernels) is imported by execute, not for --help
    from vgc_core import Geometry
    from vgc_core.spec import TrialSpec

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
    g.add_argument(
        "--vg-gains", choices=VG_GAIN_RULES,
        help="VG's k1, k2: paper (Table 2; default without --k1/--k2), matched (to the PID "
             "--kp/--kd, default Table 2's, at the plan's mean |Lambda|: like for like) or "
             "explicit (--k1 and --k2; default with them)",
    )  # fmt: skip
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
    add_backend_options(p)
    add_plant_options(p)
    p.add_argument(
        "--geometry", choices=GEOMETRY_PRESETS, default="default",
        help="simulated robot's geometry: default, or paper-fit (fitted to the paper's "
             "tips and |Lambda|, 2.2 mm rod circle; docs/model.md)",
    )  # fmt: skip
    p.add_argument(
        "--realtime", action="store_true", help="pace the trial to the wall clock (as the robot)"
    )
    p.add_argument(
        "--json", action="store_true", help="print the result as one JSON line on stdout"
    )
    p.set_defaults(handler=execute)


def build_spec(args: argparse.Namespace) -> TrialSpec:
    """The trial the options describe (InvalidParameter on bad values)."""
    from vgc_core import InvalidParameter, load_waypoints_csv
    from vgc_core.sensitivity import direction_vector
    from vgc_core.spec import TrialSpec

    if args.waypoints and args.path != "waypoints":
        raise InvalidParameter("--waypoints", args.waypoints, "only with --path waypoints")
    if args.path == "waypoints" and not args.waypoints:
        raise InvalidParameter("--waypoints", None, "a CSV file with --path waypoints")
    points = times = None
    if args.waypoints:
        loaded = load_waypoints_csv(args.waypoints)
        points, times = loaded.points_m, loaded.times_s
    displacement = None
    if args.path == "step":
        displacement = tuple(direction_vector(args.step_direction) * args.step_distance)
    return TrialSpec(
        path=args.path, controller=args.controller, kp=args.kp, ki=args.ki, kd=args.kd,
        k1=args.k1, k2=args.k2, duration_s=args.duration, rate_hz=args.rate,
        error_source=args.error_source, start=_tuple(args.start), end=_tuple(args.end),
        radius_m=args.radius, displacement_m=displacement, points_m=points, times_s=times,
        vg_gains=args.vg_gains,
    )  # fmt: skip


def _tuple(values: list[float] | None) -> tuple[float, ...] | None:
    return None if values is None else tuple(values)


class _Simulated(SimulatedPlant, total=False):
    geometry: Geometry


def execute(args: argparse.Namespace) -> int:
    from vgc_core import GEOMETRY_PRESETS, InvalidParameter, RecordingWriteError, run_spec
    from vgc_core.backends.select import make_backend

    from .progress import ProgressBar

    try:
        spec = build_spec(args)
        spec.build_path()  # bad path values are refused here, with the flags named
        duration = spec.duration
        plant, dynamics = plant_from_args(args)
        simulated: _Simulated = (
            {} if is_default(plant, dynamics) else {"plant": plant, "dynamics": dynamics}
        )
        if args.geometry != "default":
            if args.backend != "sim":
                raise InvalidParameter(
                    "--geometry", args.geometry, "default with --backend serial (the robot's own)"
                )
            simulated["geometry"] = GEOMETRY_PRESETS[args.geometry]
        backend = make_backend(
            args.backend,
            args.serial_port,
            watchdog_ms=args.watchdog_ms,
            reply_timeout_ms=args.reply_timeout_ms,
            rod_speed_limit=args.rod_speed_limit,
            tracker=args.tracker,
            tracker_config=args.tracker_config,
            **simulated,
        )
    except InvalidParameter as err:
        return fail(_as_flag(str(err)))
    rate_ok = args.rate > 0 and duration > 0  # plan_trial gives the precise refusal
    progress = ProgressBar(
        int(duration * args.rate) if rate_ok else 1, 1.0 / args.rate if rate_ok else 1.0
    )
    try:
        result = run_spec(
            backend, spec, subscribers=[progress],
            realtime=args.realtime or args.backend == "serial",
            recordings=None if args.no_record else args.recordings,
        )  # fmt: skip
    except InvalidParameter as err:
        return fail(_as_flag(str(err)))
    except RecordingWriteError as err:
        return fail(f"{err} (use --recordings DIR to record elsewhere, or --no-record)")
    finally:
        progress.close()
        shutdown = getattr(backend, "shutdown", None)  # the serial port, a host tracker
        if shutdown is not None:
            shutdown()
    if args.json:
        print_json(result.to_dict())
    else:
        _print_summary(result, getattr(backend, "tracker", None))
    if result.status == "rejected":
        sys.stderr.write(f"vgc: rejected: {result.reason}\n")
        return EXIT_REJECTED
    return EXIT_OK if result.status == "completed" else EXIT_ABORTED


_FLAG_NAMES = {
    "rate_hz": "--rate", "duration_s": "--duration", "radius_m": "--radius", "kp": "--kp",
    "kd": "--kd", "k1": "--k1", "k2": "--k2", "ki": "--ki", "end": "--end", "start": "--start",
    "vg_gains": "--vg-gains", "error_source": "--error-source",
    "tracker_config": "--tracker-config",
}  # fmt: skip


def _as_flag(message: str) -> str:
    for name, flag in _FLAG_NAMES.items():
        message = message.replace(f"{name} = ", f"{flag} = ")
    return message.replace("use k1/k2", "use --k1/--k2").replace("use kp/kd", "use --kp/--kd")


def _gains_line(controller: dict) -> str:
    gains = controller.get("gains", {})
    text = ", ".join(f"{k} {v:.4g}" for k, v in gains.items())
    origin = controller.get("gains_from") or {}
    if origin.get("rule") == "matched":
        pid = origin["pid"]
        text += (f" (matched to PID kp {pid['kp']:g}, kd {pid['kd']:g} at the plan's mean "
                 f"|Lambda| {origin['lambda_ref']:.4g})")  # fmt: skip
    elif origin.get("rule"):
        text += f" ({origin['rule']})"
    return f"gains       {text}" if text else ""


TIP_NOTES = {
    "board": "measured (the board's tracker)",
    "estimated": "estimated from the encoders (--tracker none): errors are the model's",
    "sim": "simulated on this PC (--tracker sim)",
    "ndi": "measured (the NDI tracker on this PC)",
}


def _print_summary(result, tracker=None) -> None:
    """``tracker``: the serial backend's TipTracker (None for the simulator), so that the
    summary says whether the tip errors were measured or estimated."""
    if result.status == "rejected":
        return
    lines = [
        f"status      {result.status} ({result.reason})",
        f"steps       {result.steps} at {result.rate_hz:g} Hz ({result.duration_s:.2f} s)",
        f"mean S      {result.mean_S:.4g} m^2" if result.mean_S is not None else "mean S      -",
        f"mean S_osc  {result.mean_S_osc:.4g} m^2"
        if result.mean_S_osc is not None
        else "mean S_osc  -",
        f"RMS error   {result.rms_error_m * 1000:.3f} mm" if result.rms_error_m is not None else "",
        f"max error   {result.max_error_m * 1000:.3f} mm" if result.max_error_m is not None else "",
        f"recording   {result.recording}" if result.recording else "",
        f"tip         {TIP_NOTES[tracker.tip_source]}" if tracker and result.steps else "",
        _gains_line(result.controller),
    ]
    if result.lambda_norm is not None:
        lam, kp, kd = result.lambda_norm, result.kp, result.kd
        lines += [
            f"|Lambda|    {lam.min:.3g} .. {lam.max:.3g} (mean {lam.mean:.3g})",
            f"kp          {kp.min:.4g} .. {kp.max:.4g} V/m",
            f"kd          {kd.min:.4g} .. {kd.max:.4g} V s/m",
        ]
    print("\n".join(line for line in lines if line))
