"""Replay speed: opening a 30-minute, 1 kHz recording for the 3-D replay, scrubbing to
random times (one frame each: configuration read through the index, trail, numbers), and
the dashboard's series endpoint work.

Target (issue 6): a 30-minute recording opens in under a second and scrubbing stays
smooth (a frame well under the 33 ms of a 30 fps scene).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.bench_recording import _record  # noqa: E402
from server.replay import Replay  # noqa: E402
from server.scene import TRAIL_POINTS  # noqa: E402
from vgc_core.recording import Recording, trial_series  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="a 2-minute recording")
    args = parser.parse_args()
    seconds = 120.0 if args.quick else 1800.0
    with tempfile.TemporaryDirectory() as tmp:
        path, wall = _record(Path(tmp), seconds)
        size = path.stat().st_size / 1e6
        print(
            f"{seconds / 60:.0f}-minute recording at 1 kHz: {size:.0f} MB (written in {wall:.0f} s)"
        )
        opens = []
        for _ in range(3):
            t0 = time.perf_counter()
            replay = Replay([path])
            opens.append(time.perf_counter() - t0)
            replay.close()
        med = statistics.median(opens)
        print(f"open for replay (signals + S + index): median {med * 1000:.0f} ms "
              f"(target 1 s: ratio {med:.2f})")  # fmt: skip
        replay = Replay([path])
        track = replay.tracks[0]
        rng = np.random.default_rng(0)
        times = rng.uniform(0, seconds, 200)
        frames = []
        for t in times:
            t0 = time.perf_counter()
            track.frame(float(t), TRAIL_POINTS)
            frames.append(time.perf_counter() - t0)
        frames_ms = np.array(frames) * 1000
        print(f"scrub to a random time (one frame): p50 {np.percentile(frames_ms, 50):.1f} ms, "
              f"p99 {np.percentile(frames_ms, 99):.1f} ms (a 30 fps frame is 33 ms: ratio "
              f"{np.percentile(frames_ms, 99) / 33.3:.2f})")  # fmt: skip
        replay.close()
        t0 = time.perf_counter()
        with Recording.open(path) as rec:
            trial_series(rec)
        print(
            f"series for the dashboard's plots (the whole trial): {time.perf_counter() - t0:.2f} s"
        )


if __name__ == "__main__":
    main()
