"""The serial backend over a real pseudo-terminal against `vgc rig` (its own process)
and against the C firmware's simulated board (firmware/build/host/vgc-board, built with
`make -C firmware host` when missing): achieved loop rate and step-period jitter at
1 kHz and 500 Hz, the round trip of one command, side by side in one table, and the
same trial on the in-process simulator for comparison.

    .venv/bin/python bench/bench_serial.py                  # rig and board (default)
    .venv/bin/python bench/bench_serial.py --target board   # or rig; --seconds 10

vgc-board has no tip tracker: its trials run with ``tracker="none"`` (the tip estimated
from the encoders, encoder error), and its plant is six independent rods, not the arm,
so its RMS tip error is no tracking figure (firmware/README.md).

Run on a quiet machine: the loop is paced by the host's clock and any other load shows
up as jitter (see bench/bench_sleep_baseline.py for this machine's floor).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vgc_core import CirclePath, Controller, Simulator, run_trial  # noqa: E402
from vgc_core import serial_protocol as sp  # noqa: E402
from vgc_core.backends.serial_robot import SerialLimits, SerialRobot  # noqa: E402
from vgc_core.defaults import paper_gains  # noqa: E402

BOARD = ROOT / "firmware" / "build" / "host" / "vgc-board"
TARGETS = ("rig", "board")
TRACKER = {"rig": "board", "board": "none"}
"""The tip's source per target: the rig's own tracker; vgc-board announces none."""


def _rig() -> tuple[str, subprocess.Popen]:
    proc = subprocess.Popen([sys.executable, "-m", "vgc_cli", "rig"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)  # fmt: skip
    return proc.stdout.readline().strip(), proc


def _board() -> tuple[str, subprocess.Popen]:
    if not BOARD.exists():
        print(f"building {BOARD.relative_to(ROOT)} (make -C firmware host)")
        subprocess.run(["make", "-s", "-C", str(ROOT / "firmware"), "host"], check=True)
    proc = subprocess.Popen([str(BOARD)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)  # fmt: skip
    return proc.stdout.readline().strip(), proc


def round_trip(address: str, n: int = 2000) -> np.ndarray:
    import serial

    port = serial.serial_for_url(address, baudrate=1_000_000, timeout=0)
    dec = sp.FrameDecoder()

    def ask(message: sp.Message, seq: int) -> float:
        t0 = time.perf_counter()
        port.write(sp.encode_frame(message, seq))
        while not dec.feed(port.read(4096)):
            if time.perf_counter() - t0 > 1:
                return float("nan")
        return time.perf_counter() - t0

    ask(sp.Hello(watchdog_ms=1000), 0)
    rtts = np.array([ask(sp.Heartbeat(), k + 1) for k in range(n)]) * 1000
    port.close()
    return rtts


def serial_trial(address: str, rate_hz: float, seconds: float,
                 tracker: str = "board") -> tuple[dict, np.ndarray]:  # fmt: skip
    robot = SerialRobot(address, limits=SerialLimits(reply_timeout_s=0.2), watchdog_ms=400,
                        tracker=tracker)  # fmt: skip
    robot.step_times = []
    result = run_trial(robot, Controller(paper_gains("circle", "vg")), CirclePath(),
                       rate_hz=rate_hz, duration_s=seconds, realtime=True)  # fmt: skip
    steps = np.array(robot.step_times[-result.steps :]) if result.steps else np.zeros(2)
    return result.to_dict(), steps


def measure(target: str, seconds: float) -> dict[str, str]:
    """One target's figures, as the table's cells (row name -> text)."""
    address, proc = (_rig if target == "rig" else _board)()
    cells: dict[str, str] = {}
    try:
        rtt = round_trip(address)
        cells[f"round trip (Heartbeat -> Ack), {rtt.size}: p50 / p99 / max"] = (
            f"{np.nanpercentile(rtt, 50):.3f} / {np.nanpercentile(rtt, 99):.3f} / "
            f"{np.nanmax(rtt):.3f} ms"
        )
        for rate in (1000.0, 500.0):
            result, steps = serial_trial(address, rate, seconds, TRACKER[target])
            periods = np.diff(steps) * 1000
            err = np.abs(periods - 1000.0 / rate) if periods.size else np.full(1, np.nan)
            achieved = (len(steps) - 1) / (steps[-1] - steps[0]) if len(steps) > 2 else 0
            name = f"{rate:.0f} Hz circle, {seconds:g} s"
            cells[f"{name}: status; achieved rate"] = f"{result['status']}; {achieved:.1f} Hz"
            cells[f"{name}: step-period error p50 / p99 / max"] = (
                f"{np.percentile(err, 50):.3f} / {np.percentile(err, 99):.3f} / {err.max():.3f} ms"
            )
            rms = (result["rms_error_m"] or float("nan")) * 1000
            cells[f"{name}: RMS tip error"] = f"{rms:.2f} mm" + (
                " (estimated, rod plant)" if target == "board" else ""
            )
            if result["status"] != "completed":
                print(f"{target}, {name}: {result['status']}: {result['reason']}")
    finally:
        proc.terminate()
        proc.wait(10)
    return cells


def print_table(figures: dict[str, dict[str, str]]) -> None:
    heads = {"rig": "vgc rig (Python)", "board": "vgc-board (C firmware)"}
    rows = list(dict.fromkeys(row for cells in figures.values() for row in cells))
    table = [["what", *(heads[t] for t in figures)]]
    table += [[row, *(cells.get(row, "-") for cells in figures.values())] for row in rows]
    widths = [max(len(line[i]) for line in table) for i in range(len(table[0]))]
    for line in table:
        print("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--target", choices=(*TARGETS, "both"), default="both",
                        help="the board the host talks to: vgc rig, vgc-board or both")  # fmt: skip
    parser.add_argument("--seconds", type=float, default=10.0, help="trial length (10 s)")
    args = parser.parse_args()
    seconds = args.seconds
    targets = TARGETS if args.target == "both" else (args.target,)
    print(f"the host (SerialRobot) over a real pty, the VG circle, {seconds:g} s trials")
    print_table({target: measure(target, seconds) for target in targets})
    t0 = time.perf_counter()
    sim = run_trial(Simulator(), Controller(paper_gains("circle", "vg")), CirclePath(),
                    duration_s=seconds, realtime=True)  # fmt: skip
    wall = time.perf_counter() - t0
    p = sim.pacing_ms
    print(f"simulator, same trial in real time: {wall:.2f} s wall for {seconds:.0f} s; block "
          f"lateness p50 {p['p50']:.3f} ms, p99 {p['p99']:.3f} ms, max {p['max']:.3f} ms; RMS "
          f"error {sim.rms_error_m * 1000:.2f} mm")  # fmt: skip


if __name__ == "__main__":
    main()
