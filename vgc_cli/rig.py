"""``vgc rig``: the virtual rig, a simulated robot behind the board's serial protocol."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys

from .choices import RIG_FAULTS
from .output import fail
from .plant_options import add_plant_options, plant_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rig", help="run the virtual rig (a simulated board on a pty or TCP socket)",
        description="Emulate the robot's motor-controller board: the simulated arm in real "
                    "time behind docs/serial-protocol.md. Loads (or first compiles) its "
                    "code, then prints the address to give to --serial-port once it can "
                    "answer, then serves until interrupted.",
    )  # fmt: skip
    p.add_argument("--tcp", action="store_true",
                   help="listen on a loopback TCP port instead of a pseudo-terminal")  # fmt: skip
    p.add_argument("--port", type=int, default=0, help="with --tcp: the port (default: free)")
    p.add_argument("--tracker-hz", type=float, default=80.0, help="tip tracker rate (80)")
    p.add_argument("--tracker-noise", type=float, default=1e-4, help="tracker noise σ, m")
    p.add_argument("--no-tracker", dest="tracker", action="store_false",
                   help="a board without a tip tracker: no CAP_TRACKER in its HelloAck, "
                        "never a valid tip (for a host's --tracker none, sim or ndi)")  # fmt: skip
    p.add_argument("--counts-per-m", type=int, default=1_000_000, help="encoder resolution")
    p.add_argument("--voltage-limit", type=float, default=24.0, metavar="V",
                   help="the board clamps every motor voltage to ±V and announces V in its "
                        "HelloAck (the host then sends no more than V; default 24)")  # fmt: skip
    p.add_argument("--log-commands", metavar="FILE",
                   help="write one JSON line per command received to FILE: t (the machine's "
                        "monotonic clock, s), seq, type; for SetVoltages also volts (as "
                        "received) and applied")  # fmt: skip
    p.add_argument("--fault", action="append", default=[], metavar="KIND=VALUE",
                   help=f"inject a fault (repeatable): {RIG_FAULTS}")  # fmt: skip
    add_plant_options(p)
    # The emulated board's arm keeps the n c damping reading (vgc_core.backends.rig.
    # RIG_DYNAMICS says why); --arm-damping-per coordinate runs Eq. 16's.
    p.set_defaults(handler=execute, arm_damping_per="platform")


RIG_NICE = -5
"""The virtual board's priority when the OS allows: above ordinary work, below the host's
control loop (SCHED_FIFO or nice -10, server/realtime.py)."""


def _above_ordinary_work() -> None:
    """A real board has a processor of its own; the virtual one shares the host's. When a
    busy machine descheduled it, its arm ran for tens of ms on stale voltages, and a
    tracking test failed for the load, not the code. Permitted for root or with
    CAP_SYS_NICE; otherwise the rig runs as an ordinary process."""
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, RIG_NICE)


def execute(args: argparse.Namespace) -> int:
    from vgc_core import InvalidParameter
    from vgc_core.backends.rig import VOLTAGE_LIMIT_MAX_V, RigFaults, VirtualRig, parse_fault
    from vgc_core.backends.simulator import Simulator

    faults = RigFaults()
    try:
        plant, dynamics = plant_from_args(args)
    except InvalidParameter as err:
        return fail(str(err))
    simulator = Simulator(plant=plant, dynamics=dynamics)
    try:
        for text in args.fault:
            parse_fault(text, faults)
        if not 1 <= args.tracker_hz <= 1000:
            raise ValueError(f"--tracker-hz {args.tracker_hz} is not allowed: 1 to 1000 Hz")
        if args.counts_per_m <= 0:
            raise ValueError(f"--counts-per-m {args.counts_per_m} is not allowed: > 0")
        if not 0 < args.voltage_limit <= VOLTAGE_LIMIT_MAX_V:
            raise ValueError(f"--voltage-limit {args.voltage_limit} is not allowed: above 0 "
                             f"and at most {VOLTAGE_LIMIT_MAX_V:g} V")  # fmt: skip
    except ValueError as err:
        return fail(str(err))
    try:
        rig = VirtualRig(simulator, counts_per_m=args.counts_per_m, tracker_hz=args.tracker_hz,
                         tracker_noise_m=args.tracker_noise, voltage_limit_v=args.voltage_limit,
                         faults=faults, command_log=args.log_commands,
                         tracker=args.tracker)  # fmt: skip
    except OSError as err:
        return fail(f"--log-commands {args.log_commands}: cannot write it: {err.strerror}")
    rig.warm_up()  # before the address: a host may send Hello the moment it reads it
    _above_ordinary_work()
    address = rig.open_tcp(args.port) if args.tcp else rig.open_pty()
    print(address, flush=True)  # the first stdout line: what --serial-port takes
    sys.stderr.write(rig.describe() + "\n")
    signal.signal(signal.SIGTERM, lambda *_: rig.request_stop())
    try:
        rig.run()
    except KeyboardInterrupt:
        pass
    finally:
        rig.stop()
    return 0
