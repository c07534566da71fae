"""The robot-backend options shared by `vgc run` and `vgc serve`."""

from __future__ import annotations

import argparse


def add_backend_options(p: argparse.ArgumentParser) -> None:
    """--backend, --serial-port, --watchdog-ms, --reply-timeout-ms, --rod-speed-limit."""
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
