"""Never lose a trial: SIGKILL, truncation, a corrupted chunk, full or unusable disks."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from tests.recording.conftest import record
from vgc_core import (
    CirclePath,
    Controller,
    NotARecording,
    RecordingWriteError,
    Simulator,
    UnknownRecording,
    plan_trial,
)
from vgc_core.defaults import paper_gains
from vgc_core.loop import ControlLoop
from vgc_core.recording import (
    TOPIC_STATE,
    Recording,
    TrialRecorder,
    create_recording_file,
    recover,
    resolve_recording,
)


def _state_count(rec: Recording) -> int:
    return sum(1 for _ in rec.messages(TOPIC_STATE))


def test_sigkill_mid_trial_keeps_all_but_the_last_second_and_recovers(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "vgc_cli", "run", "--path", "circle", "--duration", "30",
         "--realtime", "--recordings", str(tmp_path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        files: list[Path] = []
        while time.monotonic() < deadline and not files:
            files = list(tmp_path.glob("*.mcap"))
            time.sleep(0.05)
        assert files, "the trial never created its recording"
        started = time.monotonic()
        time.sleep(3.0)  # about 3 s of trial
        proc.send_signal(signal.SIGKILL)
        killed_after = time.monotonic() - started
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    path = files[0]
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    rec = Recording.open(path)
    assert rec.incomplete and rec.status == "incomplete"
    state = rec.state()
    assert len(state) > 0
    np.testing.assert_allclose(np.diff(state.t), 1e-3, atol=1e-9)  # contiguous from t = 0
    assert state.t[0] == 0.0
    lost = killed_after - state.t[-1]
    assert lost < 1.0, f"lost {lost:.2f} s of trial"  # chunks flushed every 0.5 s
    out = recover(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest  # original untouched
    with open(out, "rb") as f:
        assert make_reader(f).get_summary() is not None  # fully indexed
    fixed = Recording.open(out)
    assert not fixed.incomplete and fixed.status == "incomplete"
    assert "interrupted" in fixed.end["reason"]
    assert _state_count(fixed) == len(state)


def test_truncation_at_random_offsets_reads_everything_before_the_cut(recorded, tmp_path):
    result, _ = recorded
    data = Path(result.recording).read_bytes()
    full = _state_count(Recording.open(result.recording))
    rng = np.random.default_rng(7)
    offsets = sorted(int(x) for x in rng.integers(len(data) // 8, len(data) - 1, size=8))
    counts = []
    for off in offsets:
        cut = tmp_path / f"cut_{off}.mcap"
        cut.write_bytes(data[:off])
        rec = Recording.open(cut)
        assert rec.incomplete and rec.problems
        counts.append(_state_count(rec))
    assert counts == sorted(counts) and counts[-1] <= full
    assert counts[-1] > 0


def test_corrupted_chunk_is_skipped_and_the_rest_is_read(recorded, tmp_path):
    result, _ = recorded
    data = bytearray(Path(result.recording).read_bytes())
    with open(result.recording, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    victim = chunks[len(chunks) // 2]
    middle = victim.chunk_start_offset + victim.chunk_length // 2
    data[middle : middle + 64] = bytes(64)
    bad = tmp_path / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    rec = Recording.open(bad)
    count = _state_count(rec)
    assert 0 < count < 3000
    assert any("damaged" in p for p in rec.problems)
    # the chunks after the damaged one are still there
    assert max(t for t, _ in rec.messages(TOPIC_STATE)) > 2.9


def test_files_that_are_not_ours_are_refused_clearly(tmp_path, recorded):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(NotARecording, match="not an MCAP file"):
        Recording.open(junk)
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    with pytest.raises(NotARecording, match="not a vgc-lab recording"):
        Recording.open(foreign)
    newer = tmp_path / "newer.mcap"
    with open(newer, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("trial", {"format": "vgc-lab-recording", "format_version": "99"})
        w.finish()
    with pytest.raises(NotARecording, match="upgrade vgc-lab"):
        Recording.open(newer)


def _recorder(folder, **kw):
    sim = Simulator()
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, 2.0)
    controller = Controller(paper_gains("circle", "vg"))
    return sim, plan, controller, TrialRecorder(folder, plan, controller, sim, **kw)


def test_unusable_folder_fails_before_motion(tmp_path):
    not_a_folder = tmp_path / "file.txt"
    not_a_folder.write_text("x")
    sim = Simulator()
    before = sim.state.copy()
    with pytest.raises(RecordingWriteError, match="cannot create the recordings folder"):
        record(not_a_folder / "sub")
    np.testing.assert_array_equal(sim.state, before)


def test_full_disk_is_refused_before_motion(tmp_path, monkeypatch):
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage._replace(free=1_000_000))
    _, _, _, recorder = _recorder(tmp_path)
    with pytest.raises(RecordingWriteError, match="not enough free space"):
        recorder.open()
    assert list(tmp_path.glob("*.mcap")) == []


def test_device_full_at_start_is_refused(tmp_path):
    with open("/dev/full", "wb", buffering=0) as full:
        _, _, _, recorder = _recorder(tmp_path, stream=full)
        with pytest.raises(RecordingWriteError, match="No space left on device"):
            recorder.open()


class _FillingFile:
    """A real file that runs out of space after ``limit`` bytes (ENOSPC)."""

    def __init__(self, path: Path, limit: int) -> None:
        self._f = open(path, "wb")  # noqa: SIM115
        self._limit = limit

    def write(self, data: bytes) -> int:
        if self._f.tell() + len(data) > self._limit:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self._f.write(data)

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        self._f.flush()

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


def test_write_error_during_a_trial_stops_it_and_keeps_what_was_written(tmp_path):
    target = tmp_path / "filling.mcap"
    stream = _FillingFile(target, limit=100_000)  # a 2 s trial needs about 200 kB
    # a short queue, so that the loop waits for the disk as an offline trial does
    sim, plan, controller, recorder = _recorder(tmp_path, stream=stream, queue_blocks=2)
    loop = ControlLoop(sim, controller, plan, block_s=0.05)
    recorder.open()
    recorder.on_fault = loop.abort
    loop.subscribe(recorder)
    result = loop.run()
    recorder.finish(result)
    stream.close()
    assert result.status == "aborted"
    assert "writing the recording failed" in result.reason and "No space" in result.reason
    assert result.steps < plan.steps
    rec = Recording.open(target)
    assert rec.incomplete and _state_count(rec) > 100  # everything before the fault


def test_names_never_collide_and_never_escape(tmp_path):
    created = [create_recording_file(tmp_path, "circle", "vg") for _ in range(5)]
    for _, handle in created:
        handle.close()
    paths = {path for path, _ in created}
    assert len(paths) == 5 and all(p.parent == tmp_path for p in paths)
    name = sorted(paths)[0].name
    assert resolve_recording(tmp_path, name) == (tmp_path / name).resolve()
    outside = tmp_path.parent / "outside.mcap"
    outside.write_bytes(b"x")
    (tmp_path / "link.mcap").symlink_to(outside)
    for bad in ("../outside.mcap", "/etc/passwd", "a/b.mcap", ".hidden.mcap", "link.mcap",
                "x.txt", "missing.mcap"):  # fmt: skip
        with pytest.raises(UnknownRecording):
            resolve_recording(tmp_path, bad)


def test_time_range_reads_use_the_index(recorded):
    result, _ = recorded
    rec = Recording.open(result.recording)
    window = list(rec.messages(TOPIC_STATE, 1.5, 1.6))
    assert len(window) == 100
    assert window[0][0] == pytest.approx(1.5) and window[-1][0] < 1.6
    assert all("config" in m and "t" not in m for _, m in window)  # format 2: t is the log time
    part = rec.state(2.0, None)
    assert len(part) == 1000 and part.t[0] == pytest.approx(2.0)
    assert json.loads(rec.attachment("path.json"))["duration_s"] == 3.0
