"""How precisely can this machine pace a loop at all? A bare sleep-to-deadline loop.

The control loop's realtime pacing cannot be better than this; compare its jitter
(bench_recording.py) with these numbers before blaming the code.
"""

from __future__ import annotations

import time

import numpy as np


def measure(period_s: float = 0.01, blocks: int = 1000) -> dict[str, float]:
    """Period errors (ms) of a bare sleep-to-deadline loop: p50, p99, max."""
    t0 = time.perf_counter()
    stamps = []
    for k in range(1, blocks + 1):
        lag = t0 + k * period_s - time.perf_counter()
        if lag > 0:
            time.sleep(lag)
        stamps.append(time.perf_counter())
    err = np.abs(np.diff(stamps) - period_s) * 1000
    return {"p50": float(np.percentile(err, 50)), "p99": float(np.percentile(err, 99)),
            "max": float(err.max())}  # fmt: skip


def main(period_s: float = 0.01, blocks: int = 1000) -> None:
    r = measure(period_s, blocks)
    print(f"bare {period_s * 1000:.0f} ms sleep loop, {blocks} periods: error p50 "
          f"{r['p50']:.3f} ms, p99 {r['p99']:.3f} ms, max {r['max']:.3f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
