"""Core speed: per-step cost of the closed loop, real-time factor, batched gain sets,
and the start-up of a second `vgc run` process (compiled code cached).

Targets (issue 2, on a 2-core machine): >= 200x real time (<= 5 us a control step,
everything included), 1,000 gain sets on a 10 s path in <= 15 s, and a second
`vgc run` that starts computing in < 1 s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from vgc_core import CirclePath, Controller, ControlLoop, Geometry, Simulator, VGGains  # noqa: E402
from vgc_core.backends.base import SampleBlock  # noqa: E402
from vgc_core.backends.simulator import batch_scores  # noqa: E402
from vgc_core.controllers import ServoState  # noqa: E402
from vgc_core.defaults import paper_gains  # noqa: E402
from vgc_core.fluctuation import sample_stride  # noqa: E402
from vgc_core.planning import plan_trial  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_kernel(plan, controller) -> float:
    """Seconds for the whole trial in one compiled block (no Python per step)."""
    sim = Simulator()

    def once() -> None:
        servo = ServoState(sim.prepare(plan))
        sim.run_block(controller, servo, plan, SampleBlock.empty(0, plan.steps))

    once()
    return _median_time(once, 7)


def bench_loop(plan, controller) -> float:
    """Seconds for the same trial through ControlLoop (blocks, S, stats)."""
    sim = Simulator()
    ControlLoop(sim, controller, plan).run()
    return _median_time(lambda: ControlLoop(sim, controller, plan).run(), 7)


def bench_batch(plan, n: int) -> float:
    sim = Simulator()
    k1 = np.linspace(2000.0, 20000.0, n)
    controllers = [Controller(VGGains(k1=k, ki=19.0, k2=0.04)) for k in k1]
    batch_scores(sim, controllers[:2], plan, sample_stride(plan.dt))  # compile / load
    t0 = time.perf_counter()
    batch_scores(sim, controllers, plan, sample_stride(plan.dt))
    return time.perf_counter() - t0


def bench_startup() -> tuple[float, float, float]:
    """(median wall time of a 10-step `vgc run`, of `vgc --help`, of `python -c pass`),
    compile cache warm."""
    vgc = [sys.executable, "-m", "vgc_cli", "run", "--path", "step", "--duration", "0.01",
           "--json"]  # fmt: skip
    subprocess.run(vgc, check=True, capture_output=True, cwd=ROOT)  # warm the cache
    run = _median_time(lambda: subprocess.run(vgc, check=True, capture_output=True, cwd=ROOT), 5)
    help_ = [sys.executable, "-m", "vgc_cli", "--help"]
    shown = _median_time(lambda: subprocess.run(help_, check=True, capture_output=True), 7)
    bare = _median_time(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), 5)
    return run, shown, bare


def _print_startup() -> None:
    run, shown, bare = bench_startup()
    print(f"`vgc --help`: {shown:.3f} s wall (target 0.2 s: ratio {shown / 0.2:.2f}); "
          f"python itself {bare:.3f} s")  # fmt: skip
    print(
        f"second `vgc run` (10 steps, warm cache): {run:.2f} s wall, of which python "
        f"itself {bare:.2f} s (target 0.35 s: ratio {run / 0.35:.2f})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="100 gain sets instead of 1000")
    parser.add_argument("--startup", action="store_true", help="only the start-up rows")
    args = parser.parse_args()
    if args.startup:
        _print_startup()
        return
    plan = plan_trial(Geometry(), CirclePath(), 1000.0, 10.0)
    vg = Controller(paper_gains("circle", "vg"))

    kernel = bench_kernel(plan, vg)
    loop = bench_loop(plan, vg)
    steps = plan.steps
    print(f"closed-loop kernel: {kernel / steps * 1e6:.2f} us/step (median of 7, 10 s circle)")
    rtf = plan.duration_s / loop
    print(f"ControlLoop:        {loop / steps * 1e6:.2f} us/step, real-time factor "
          f"{rtf:.0f}x (target 200x: ratio {rtf / 200:.2f})")  # fmt: skip

    n = 100 if args.quick else 1000
    batch = bench_batch(plan, n)
    per_1000 = batch / n * 1000
    print(f"batch: {n} VG gain sets x 10 s circle in {batch:.1f} s "
          f"({batch / (n * steps) * 1e6:.2f} us per trial-step on {os.cpu_count()} cores); "
          f"1000 sets: {per_1000:.1f} s (target 15 s: ratio {per_1000 / 15:.2f})")  # fmt: skip

    _print_startup()


if __name__ == "__main__":
    main()
