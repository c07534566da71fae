"""The recordings index with a big folder: rebuild time, and how fast it lists.

A folder of N recordings is made of N names for one short real recording (hard links:
the index lstats and reads each name as it would any other file). Printed: the time to build
the index from nothing, then medians over repeated listings of

* ``sync + list all (JSON)`` — what GET /api/recordings does without filters (an lstat
  of every entry, then every row's stored JSON; a repeated listing of an unchanged
  index comes from a small cache), and the same with the cache defeated;
* ``list, tag filter`` and ``list, text filter``;
* ``HTTP GET /api/recordings`` — the same through a real `vgc serve` (JSON included).

Target (issue 14): 10,000 recordings list in under 200 ms.

    python bench/bench_index.py [--count 10000] [--repeats 15] [--no-http]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vgc_core import Controller, Simulator, StepPath, run_trial  # noqa: E402
from vgc_core.defaults import paper_gains  # noqa: E402
from vgc_core.recording.index import Query, RecordingIndex  # noqa: E402

TARGET_MS = 200.0


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times)


def _uncached(idx: RecordingIndex) -> bytes:
    idx._version += 1  # as after any change: the listing is built again
    return idx.query_json(sync=False)


def make_folder(folder: Path, count: int) -> None:
    seed = folder / "seed"
    result = run_trial(Simulator(), Controller(paper_gains("step", "vg")), StepPath(),
                       duration_s=0.2, recordings=seed)  # fmt: skip
    source = Path(result.recording)
    for i in range(count):  # hard links: distinct names, one file's worth of disk
        os.link(source, folder / f"20260101-{i:06d}_step_vg.mcap")
    shutil.rmtree(seed)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--count", type=int, default=10_000)
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--no-http", action="store_true", help="skip the server measurement")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "recordings"
        folder.mkdir()
        t0 = time.perf_counter()
        make_folder(folder, args.count)
        size = next(folder.iterdir()).stat().st_size / 1e3
        print(f"bench_index: {os.cpu_count()} cores, {args.count} recordings ({size:.0f} kB each) "
              f"made in {time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip
        t0 = time.perf_counter()
        idx = RecordingIndex(folder)
        changes = idx.sync()
        build_s = time.perf_counter() - t0
        print(f"index built from nothing: {build_s:.1f} s ({changes['added']} rows, "
              f"{build_s / args.count * 1000:.2f} ms per recording)", flush=True)  # fmt: skip
        idx.annotate(f"20260101-{0:06d}_step_vg.mcap", notes="the first", tags=["first"])
        rows = idx.query()
        assert len(rows) == args.count, len(rows)
        worst = 0.0
        for name, fn in (
            ("sync + list all (JSON)", lambda: idx.query_json()),
            ("  same, uncached", lambda: (idx.sync(), _uncached(idx))),
            ("list, tag filter", lambda: idx.query_json(Query(tag="first"))),
            ("list, text filter", lambda: idx.query_json(Query(text="000123"))),
            ("list all as dicts", lambda: idx.query()),
        ):
            ms = _median_ms(fn, args.repeats)
            if name.startswith(("sync", "  same")):
                worst = max(worst, ms)
            print(f"{name:>24}: median {ms:7.1f} ms", flush=True)
        if not args.no_http:
            import httpx

            from tests.server.conftest import start_server, stop_server

            server = start_server(Path(tmp))
            try:
                with httpx.Client(base_url=server.url, timeout=120) as c:
                    first = time.perf_counter()
                    assert len(c.get("/api/recordings").json()) == args.count
                    first_ms = (time.perf_counter() - first) * 1000
                    print(f"{'HTTP, first':>24}: {first_ms:7.0f} ms")
                    ms = _median_ms(lambda: c.get("/api/recordings").content, args.repeats)
                    worst = max(worst, ms)
                    print(f"{'HTTP GET /api/recordings':>24}: median {ms:7.1f} ms", flush=True)
                    ms = _median_ms(lambda: c.get("/api/recordings", params={"limit": 100}).content,
                                    args.repeats)  # fmt: skip
                    print(f"{'HTTP, first 100':>24}: median {ms:7.1f} ms", flush=True)
            finally:
                stop_server(server)
    ok = worst <= TARGET_MS
    print(f"worst listing median {worst:.1f} ms: target <= {TARGET_MS:.0f} ms "
          f"{'met' if ok else 'NOT met'}")  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
