"""Recording speed: writer throughput, loop stall while recording at 1 kHz, file size,
open/summary and seek on a 30-minute recording, compare of two 10-minute recordings.

Targets (issue 4): seek to the middle of a 30-minute, 1 kHz recording < 50 ms; compare
two 10-minute recordings <= 2 s; the control loop never blocks on disk.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from vgc_core import CirclePath, Controller, Simulator, run_trial  # noqa: E402
from vgc_core.defaults import paper_gains  # noqa: E402
from vgc_core.loop import ControlLoop  # noqa: E402
from vgc_core.planning import plan_trial  # noqa: E402
from vgc_core.recording import TOPIC_STATE, Recording, TrialRecorder, compare_recordings  # noqa: E402


def _record(folder: Path, seconds: float, kind: str = "vg") -> tuple[Path, float]:
    t0 = time.perf_counter()
    result = run_trial(Simulator(), Controller(paper_gains("circle", kind)), CirclePath(),
                       duration_s=seconds, recordings=folder)  # fmt: skip
    return Path(result.recording), time.perf_counter() - t0


def _periods(recorder: bool, seconds: float, folder: Path) -> tuple[np.ndarray, float]:
    sim = Simulator()
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, seconds)
    controller = Controller(paper_gains("circle", "vg"))
    loop = ControlLoop(sim, controller, plan, realtime=True)
    stamps: list[float] = []
    loop.subscribe(lambda block: stamps.append(time.perf_counter()))
    rec = None
    if recorder:
        rec = TrialRecorder(folder, plan, controller, sim, realtime=True)
        rec.open()
        rec.on_fault = loop.abort
        loop.subscribe(rec)
    result = loop.run()
    if rec is not None:
        rec.finish(result)
    periods = np.diff(stamps) * 1000.0  # ms between 10 ms blocks
    return periods, (rec.max_enqueue_s if rec else 0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="shorter recordings (smoke run)")
    args = parser.parse_args()
    long_s, ten_min = (120.0, 60.0) if args.quick else (1800.0, 600.0)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path, wall = _record(folder, 60.0)
        rec = Recording.open(path)
        n_msgs = sum(1 for _ in rec.messages(TOPIC_STATE))
        size_mb = path.stat().st_size / 1e6
        print(f"60 s trial at 1 kHz: {size_mb:.1f} MB ({size_mb:.1f} MB per minute), "
              f"{n_msgs} state messages; simulate + record {wall:.1f} s wall "
              f"({n_msgs / wall:,.0f} state messages/s with the arm and path views)")  # fmt: skip

        for with_rec in (False, True):
            periods, enqueue = _periods(with_rec, 10.0, folder)
            err = np.abs(periods - 10.0)
            p50, p99, worst = (float(np.percentile(err, q)) for q in (50, 99, 100))
            label = "recording" if with_rec else "no recording"
            print(
                f"realtime 1 kHz loop, 10 ms blocks, {label}: block-period error p50 "
                f"{p50:.3f} ms, p99 {p99:.3f} ms, max {worst:.3f} ms"
                + (f"; worst hand-over to the writer {enqueue * 1e6:.0f} us" if with_rec else "")
            )

        path, wall = _record(folder, long_s)
        print(
            f"{long_s / 60:.0f}-minute recording: {path.stat().st_size / 1e6:.0f} MB, "
            f"written in {wall:.0f} s"
        )
        opens, seeks = [], []
        for _ in range(5):
            t0 = time.perf_counter()
            r = Recording.open(path)
            r.summary()
            opens.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            first = next(r.messages(TOPIC_STATE, long_s / 2, long_s / 2 + 0.01))
            seeks.append(time.perf_counter() - t0)
            assert abs(first[0] - long_s / 2) < 1e-6
        print(f"open + summary: median {statistics.median(opens) * 1000:.1f} ms; seek to the "
              f"middle and read one message: median {statistics.median(seeks) * 1000:.1f} ms "
              f"(target 50 ms: ratio {statistics.median(seeks) / 0.05:.2f})")  # fmt: skip

        a, _ = _record(folder, ten_min, "pid")
        b, _ = _record(folder, ten_min, "vg")
        t0 = time.perf_counter()
        comparison = compare_recordings(a, b)
        took = time.perf_counter() - t0
        print(f"compare two {ten_min / 60:.0f}-minute recordings: {took:.2f} s "
              f"(target 2 s: ratio {took / 2:.2f}); reduction "
              f"{comparison.mean_S_reduction_percent:.1f}%")  # fmt: skip


if __name__ == "__main__":
    main()
