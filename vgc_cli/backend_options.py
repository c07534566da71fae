"""The robot-backend options shared by `vgc run` and `vgc serve`."""

from __future__ import annotations

import argparse

from .choices import TRACKERS


def add_backend_options(p: argparse.ArgumentParser) -> None:
    """--backend, --serial-port, --watchdog-ms, --reply-timeout-ms, --rod-speed-limit,
    --tracker, --tracker-config."""
    g = p.add_argument_group("robot")
    g.add_argument(
        "--backend",
        default="sim",
        choices=("sim", "serial"),
        help="sim (default) or serial: the robot's board (trials run in real time)",
    )
    g.add_argument(
        "--serial-port",
        metavar="URL",
        help="the board's pyserial URL with --backend serial (/dev/ttyUSB0, "
        "socket://127.0.0.1:PORT, or what `vgc rig` prints)",
    )
    g.add_argument(
        "--watchdog-ms",
        type=int,
        default=50,
        help="serial: the board zeroes its outputs after this long without a command (default 50)",
    )
    g.add_argument(
        "--reply-timeout-ms",
        type=float,
        default=20.0,
        help="serial: silence from the board longer than this is a fault (20)",
    )
    g.add_argument(
        "--rod-speed-limit",
        type=float,
        default=0.5,
        metavar="M_PER_S",
        help="serial: a rod moving faster than this stops the trial (default 0.5 m/s)",
    )
    g.add_argument(
        "--tracker",
        choices=TRACKERS,
        default="board",
        help="serial: where the tip comes from: board (default; the board's tracker, "
        "which it must announce), none (estimated from the encoders; no task-space "
        "error), sim (simulated on this PC, for tests) or ndi (an NDI tracker on this "
        "PC, needs scikit-surgerynditracker)",
    )
    g.add_argument(
        "--tracker-config",
        metavar="FILE",
        help="serial: JSON options of --tracker sim (rate_hz, noise_m, seed) or ndi "
        "(settings, tool, base_from_tracker, tip_offset_m, poll_s); README.md",
    )
