"""Recording speed: writer throughput, loop stall while recording at 1 kHz, file size,
open/summary and seek on a 30-minute recording, compare of two 10-minute recordings.

Targets (issue 4): seek to the middle of a 30-minute, 1 kHz recording < 50 ms; compare
two 10-minute recordings <= 2 s; the control loop never blocks on disk. Issue 16: a
1 kHz trial with the 40 Hz arm view <= 7 MB per minute, at an encoding cost <= 15 % of
the trial's compute (a realtime trial's: one core for the trial's duration).
"""

from __future__ import annotations

import argparse
import io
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
from vgc_core.recording.mcapwriter import ChunkedWriter  # noqa: E402
from vgc_core.recording.writer import CHUNK_BYTES, FLUSH_EVERY_S  # noqa: E402

SIZE_TARGET_MB_PER_MIN = 7.0
COST_TARGET_PERCENT = 15.0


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


def _rewritten(path: Path, leave_out: str | None = None) -> tuple[int, int]:
    """(bytes, message index bytes) of ``path`` written again as a realtime trial writes
    it (a chunk closed every FLUSH_EVERY_S of trial time), without the messages of topic
    ``leave_out`` if given."""
    from mcap.reader import make_reader

    buf = io.BytesIO()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        w = ChunkedWriter(buf, chunk_size=CHUNK_BYTES)
        w.start(profile="", library="bench")
        sid = {k: w.register_schema(s.name, s.encoding, s.data) for k, s in summary.schemas.items()}
        cid = {k: w.register_channel(c.topic, c.message_encoding, sid[c.schema_id])
               for k, c in summary.channels.items()}  # fmt: skip
        for meta in reader.iter_metadata():
            w.add_metadata(meta.name, dict(meta.metadata))
        for a in reader.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        flushed = None
        for _schema, channel, m in reader.iter_messages(log_time_order=True):
            if channel.topic == leave_out:
                continue
            if flushed is None or m.log_time - flushed >= FLUSH_EVERY_S * 1e9:
                w.flush()
                flushed = m.log_time
            w.add_message(cid[channel.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    with open(path, "rb") as f:  # the indexes' share, from the file as written
        written = make_reader(f).get_summary()
    chunks = written.chunk_indexes if written is not None else []
    indexes = sum(int(c.message_index_length) for c in chunks)
    return len(buf.getvalue()), indexes


def _size_rows(folder: Path, seconds: float) -> None:
    """Issue 16's numbers on the 10 s VG circle: MB per minute per channel and in all."""
    from mcap.reader import make_reader

    path, _ = _record(folder, seconds)
    per_min = 60.0 / seconds / 1e6
    offline = path.stat().st_size * per_min
    realtime, indexes = _rewritten(path)
    live = realtime * per_min
    print(f"recording size, {seconds:g} s VG circle at 1 kHz with the 40 Hz arm view: "
          f"{offline:.2f} MB per minute as written offline, {live:.2f} MB per minute in "
          f"0.5 s chunks as a realtime trial writes it (target {SIZE_TARGET_MB_PER_MIN:g} "
          f"MB/min: ratio {live / SIZE_TARGET_MB_PER_MIN:.2f})")  # fmt: skip
    with open(path, "rb") as f:
        attachments = {a.name: len(a.data) for a in make_reader(f).iter_attachments()}
    parts = [f"{t} {(realtime - _rewritten(path, t)[0]) * per_min:.2f}"
             for t in ("/control/state", "/viz/arm", "/viz/path")]  # fmt: skip
    parts += [f"{n} {b * per_min:.2f}" for n, b in attachments.items() if b > 10_000]
    print("  of which, MB per minute (what leaving each out saves): " + ", ".join(parts)
          + f"; message indexes (16 bytes a message) {indexes * per_min:.2f}")  # fmt: skip


def _cost_row(folder: Path, seconds: float) -> None:
    """The recorder's CPU time for a trial (blocks replayed into it, writing to memory)
    per second of trial: the share of one core a realtime trial's recorder takes."""
    sim = Simulator()
    controller = Controller(paper_gains("circle", "vg"))
    blocks: list = []
    t0 = time.process_time()
    result = run_trial(sim, controller, CirclePath(), duration_s=seconds,
                       subscribers=[blocks.append])  # fmt: skip
    simulate = time.process_time() - t0
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, seconds)
    costs = []
    for _ in range(3):
        rec = TrialRecorder(folder, plan, controller, sim, stream=io.BytesIO())
        t0 = time.process_time()
        rec.open()
        for block in blocks:
            rec(block)
        rec.finish(result)
        costs.append(time.process_time() - t0)
    cost = min(costs) / seconds
    share = 100 * cost
    print(f"encoding cost (JSON, views, zstd, MCAP; best of 3): {cost * 1000:.0f} ms CPU per "
          f"second of trial = {share:.1f} % of one core at real time (target "
          f"{COST_TARGET_PERCENT:g} %: ratio {share / COST_TARGET_PERCENT:.2f}); simulating "
          f"it offline: {simulate / seconds * 1000:.0f} ms CPU per second")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="shorter recordings (smoke run)")
    args = parser.parse_args()
    long_s, ten_min = (120.0, 60.0) if args.quick else (1800.0, 600.0)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        _size_rows(folder, 10.0)
        _cost_row(folder, 10.0)
        path, wall = _record(folder, 60.0)
        rec = Recording.open(path)
        n_msgs = sum(1 for _ in rec.messages(TOPIC_STATE))
        size_mb = path.stat().st_size / 1e6
        print(f"60 s trial at 1 kHz: {size_mb:.1f} MB ({size_mb:.2f} MB per minute, target "
              f"{SIZE_TARGET_MB_PER_MIN:g}), "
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
