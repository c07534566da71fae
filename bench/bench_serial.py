"""The serial backend over a real pseudo-terminal against `vgc rig` (its own process):
achieved loop rate and step-period jitter at 1 kHz and 500 Hz, the round trip of one
command, and the same trial on the in-process simulator for comparison.

Run on a quiet machine: the loop is paced by the host's clock and any other load shows
up as jitter (see bench/bench_sleep_baseline.py for this machine's floor).
"""

from __future__ import annotations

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


def _rig() -> tuple[str, subprocess.Popen]:
    proc = subprocess.Popen([sys.executable, "-m", "vgc_cli", "rig"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)  # fmt: skip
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


def serial_trial(address: str, rate_hz: float, seconds: float) -> tuple[dict, np.ndarray]:
    robot = SerialRobot(address, limits=SerialLimits(reply_timeout_s=0.2), watchdog_ms=400)
    robot.step_times = []
    result = run_trial(robot, Controller(paper_gains("circle", "vg")), CirclePath(),
                       rate_hz=rate_hz, duration_s=seconds, realtime=True)  # fmt: skip
    steps = np.array(robot.step_times[-result.steps :]) if result.steps else np.zeros(2)
    return result.to_dict(), steps


def main() -> None:
    seconds = 10.0
    address, rig = _rig()
    try:
        rtt = round_trip(address)
        print(f"round trip of one command over the pty (Heartbeat -> Ack), {rtt.size}: p50 "
              f"{np.nanpercentile(rtt, 50):.3f} ms, p99 {np.nanpercentile(rtt, 99):.3f} ms, "
              f"max {np.nanmax(rtt):.3f} ms")  # fmt: skip
        for rate in (1000.0, 500.0):
            result, steps = serial_trial(address, rate, seconds)
            periods = np.diff(steps) * 1000
            err = np.abs(periods - 1000.0 / rate)
            achieved = (len(steps) - 1) / (steps[-1] - steps[0]) if len(steps) > 2 else 0
            print(f"serial, {rate:.0f} Hz circle, {seconds:.0f} s: {result['status']}; "
                  f"achieved {achieved:.1f} Hz; period error p50 {np.percentile(err, 50):.3f} ms,"
                  f" p99 {np.percentile(err, 99):.3f} ms, max {err.max():.3f} ms; RMS error "
                  f"{(result['rms_error_m'] or float('nan')) * 1000:.2f} mm")  # fmt: skip
    finally:
        rig.terminate()
        rig.wait(10)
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
