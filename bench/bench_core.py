"""Core speed: per-step cost of the closed loop, real-time factor, batched gain sets,
the start-up of `vgc` processes (compiled code cached), a recorded 10 s trial end to
end, and (``--fresh``) the first trial with nothing compiled.

Targets (issue 16, on a 2-core machine): a ControlLoop step <= 2 us (>= 500x real
time), 1,000 VG gain sets on the 10 s circle in <= 10 s, `vgc --help` <= 0.2 s, a
10-step `vgc run` <= 0.35 s, a recorded 10 s `vgc run` <= 0.67 s (>= 15x real time),
the first trial on a fresh machine <= 20 s. Each row prints its ratio to the target
(below 1: met).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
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


def bench_recorded_trial() -> tuple[float, float]:
    """(median wall time of a recorded 10 s circle `vgc run`, of the same unrecorded),
    compile cache warm."""
    with tempfile.TemporaryDirectory() as tmp:
        base = [sys.executable, "-m", "vgc_cli", "run", "--path", "circle", "--duration", "10",
                "--json"]  # fmt: skip
        rec = [*base, "--recordings", tmp]
        subprocess.run(rec, check=True, capture_output=True, cwd=ROOT)
        recorded = _median_time(lambda: subprocess.run(rec, check=True, capture_output=True,
                                                       cwd=ROOT), 3)  # fmt: skip
    bare = [*base, "--no-record"]
    unrecorded = _median_time(lambda: subprocess.run(bare, check=True, capture_output=True,
                                                     cwd=ROOT), 3)  # fmt: skip
    return recorded, unrecorded


def bench_fresh_compile() -> float:
    """Wall time of a first 50-step circle `vgc run` with an empty kernel cache (what a fresh
    machine pays before its first trial)."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": tmp}
        vgc = [sys.executable, "-m", "vgc_cli", "run", "--path", "circle", "--duration",
               "0.05", "--no-record", "--json"]  # fmt: skip
        t0 = time.perf_counter()
        subprocess.run(vgc, check=True, capture_output=True, cwd=ROOT, env=env)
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
    parser.add_argument("--fresh", action="store_true",
                        help="also time a first trial with nothing compiled (minutes)")  # fmt: skip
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
    per_step = loop / steps * 1e6
    rtf = plan.duration_s / loop
    print(f"ControlLoop:        {per_step:.2f} us/step, real-time factor {rtf:.0f}x "
          f"(target 2 us, 500x: ratio {per_step / 2.0:.2f})")  # fmt: skip

    n = 100 if args.quick else 1000
    batch = bench_batch(plan, n)
    per_1000 = batch / n * 1000
    print(f"batch: {n} VG gain sets x 10 s circle in {batch:.1f} s "
          f"({batch / (n * steps) * 1e6:.2f} us per trial-step on {os.cpu_count()} cores); "
          f"1000 sets: {per_1000:.1f} s (target 10 s: ratio {per_1000 / 10:.2f})")  # fmt: skip

    _print_startup()
    recorded, unrecorded = bench_recorded_trial()
    print(f"10 s circle `vgc run`, end to end: recorded {recorded:.2f} s "
          f"({10 / recorded:.1f}x real time), unrecorded {unrecorded:.2f} s "
          f"(target 0.67 s recorded: ratio {recorded / 0.67:.2f})")  # fmt: skip
    if args.fresh:
        fresh = bench_fresh_compile()
        print(f"first 50-step `vgc run` with nothing compiled: {fresh:.1f} s "
              f"(target 20 s: ratio {fresh / 20:.2f})")  # fmt: skip


if __name__ == "__main__":
    main()
