"""Format 2 (issue 16, recordings a quarter the size): a minute of a 1 kHz trial with
the arm view fits in 7 MB, every number is the simulator's to its documented
resolution (docs/recording-format.md, ``format.STATE_DECIMALS``), the fields left out of
the messages come back exactly, the files pass mcap's own checks, and format-1
recordings still open and compare."""

from __future__ import annotations

import io
import re
import zlib
from pathlib import Path

import numpy as np
import orjson
import pytest
import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

from tests.recording.conftest import concat, record
from tests.recording.v1 import write_v1
from vgc_core.fluctuation import sample_stride
from vgc_core.recording import TOPIC_STATE, Recording, compare_recordings
from vgc_core.recording import format as fmt
from vgc_core.recording.mcapwriter import ChunkedWriter
from vgc_core.recording.ticks import decode_column, encode_column, quantized
from vgc_core.recording.writer import CHUNK_BYTES, FLUSH_EVERY_S

TARGET_MB_PER_MINUTE = 7.0
"""Issue 16's target for a 1 kHz trial with the 40 Hz arm view (format 1: 28-29)."""
DOCUMENTED_RESOLUTION = {
    "x_desired": 1e-8, "x_actual": 1e-8, "rods_actual": 1e-8, "voltage": 1e-5, "config": 1e-6,
    "lambda_norm": 1e-5, "kp": 1e-3, "kd": 1e-6,
}  # fmt: skip
"""SI units; the table of docs/recording-format.md ("Precision")."""
ALL_FIELDS = ("t", "x_desired", "x_actual", "rods_desired", "rods_actual", "voltage", "config",
              "lambda_vec", "lambda_norm", "kp", "ki", "kd", "S", "S_osc")  # fmt: skip


def _per_minute(size_bytes: int, seconds: float) -> float:
    return size_bytes / 1e6 * 60.0 / seconds


def _as_realtime(path: str | Path) -> int:
    """Bytes of the same records written as a realtime trial writes them: the chunk is
    closed every FLUSH_EVERY_S of trial time (smaller chunks compress less well)."""
    buf = io.BytesIO()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = ChunkedWriter(buf, chunk_size=CHUNK_BYTES)
        w.start(profile="", library="realtime pattern")
        schemas = {sid: w.register_schema(s.name, s.encoding, s.data)
                   for sid, s in summary.schemas.items()}  # fmt: skip
        channels = {cid: w.register_channel(c.topic, c.message_encoding, schemas[c.schema_id])
                    for cid, c in summary.channels.items()}  # fmt: skip
        for meta in reader.iter_metadata():
            w.add_metadata(meta.name, dict(meta.metadata))
        for a in reader.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        flushed = None
        for _schema, channel, m in reader.iter_messages(log_time_order=True):
            if flushed is None or m.log_time - flushed >= FLUSH_EVERY_S * 1e9:
                w.flush()
                flushed = m.log_time
            w.add_message(channels[channel.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    return len(buf.getvalue())


def test_a_minute_of_a_1_khz_trial_with_the_arm_view_is_under_7_mb(recorded, tmp_path):
    result, _ = recorded  # 3 s of the VG circle at 1 kHz, arm view at 40 Hz
    pid = record(tmp_path, "pid", 3.0)
    for trial in (result, pid):
        offline = _per_minute(Path(trial.recording).stat().st_size, 3.0)
        realtime = _per_minute(_as_realtime(trial.recording), 3.0)
        assert offline < TARGET_MB_PER_MINUTE, (trial.recording, offline)
        assert realtime < TARGET_MB_PER_MINUTE, (trial.recording, realtime)
        assert offline > 1.0  # and the state stream is still there, a message per step
        with open(trial.recording, "rb") as f:
            counts = make_reader(f).get_summary().statistics.channel_message_counts
        assert 3000 in counts.values()


def _half(decimals: int) -> float:
    """Half a resolution step, with room for the double nearest to a decimal."""
    return 0.5 * 10.0**-decimals * (1 + 1e-9)


def test_every_number_is_the_simulator_s_within_its_documented_resolution(recorded):
    result, blocks = recorded
    with Recording.open(result.recording) as rec:
        state = rec.state()
        stride = sample_stride(1.0 / rec.rate_hz, rec.sample_period_s)
    sampled = np.arange(len(state)) % stride == 0
    assert {k: 10.0**-d for k, d in fmt.STATE_DECIMALS.items()} == pytest.approx(
        DOCUMENTED_RESOLUTION
    )
    for name, decimals in fmt.STATE_DECIMALS.items():
        got, true = getattr(state, name), concat(blocks, name)
        assert np.abs(got - true).max() <= _half(decimals), name
        # ...and that resolution is what the file holds, not something finer
        rounded = got if name not in ("x_desired", "x_actual") else got[~sampled]
        np.testing.assert_array_equal(rounded, np.round(rounded, decimals), err_msg=name)
    for name in ("x_desired", "x_actual"):  # the fluctuation index's samples: exact
        np.testing.assert_array_equal(getattr(state, name)[sampled], concat(blocks, name)[sampled])
    for name in ("t", "ki", "S", "S_osc"):
        np.testing.assert_array_equal(getattr(state, name), concat(blocks, name), err_msg=name)
    # left out of the messages: the plan's rods (plan.npz) and Lambda = |Lambda| direction
    rods = fmt.PLAN_DECIMALS["rods_desired"]
    assert np.abs(state.rods_desired - concat(blocks, "rods_desired")).max() <= _half(rods)
    lam_err = np.abs(state.lambda_vec - concat(blocks, "lambda_vec")).max()
    assert lam_err <= _half(fmt.STATE_DECIMALS["lambda_norm"]) + 25 * _half(
        fmt.PLAN_DECIMALS["direction"]
    )


def test_a_pid_s_gains_are_its_own_exactly(tmp_path):
    blocks: list = []
    result = record(tmp_path, "pid", 0.5, blocks)
    with Recording.open(result.recording) as rec:
        state, cols = rec.state(), rec.columns()
    for name in ("kp", "kd"):
        np.testing.assert_array_equal(getattr(state, name), concat(blocks, name))
        np.testing.assert_array_equal(cols[name], concat(blocks, name))


def _state_messages(path: str) -> list[tuple[int, bytes]]:
    with open(path, "rb") as f:
        return [(m.sequence, m.data) for _s, _c, m in make_reader(f).iter_messages([TOPIC_STATE])]


def test_the_messages_hold_fixed_width_numbers_and_leave_out_what_is_recomputed(recorded):
    """Read with the plain mcap package: what Foxglove parses."""
    result, blocks = recorded
    messages = _state_messages(result.recording)
    assert [step for step, _ in messages] == list(range(3000))  # every step, in order
    step, text = messages[123]
    msg = orjson.loads(text)
    assert set(msg) == {"x_desired", "x_actual", "rods_actual", "voltage", "config",
                        "lambda_norm", "kp", "kd", "S", "S_osc"}  # fmt: skip
    numbers = re.findall(rb'"x_actual":\[([^\]]*)\]', text)[0].split(b",")
    assert all(re.fullmatch(rb"-?\d+\.\d{8}", n) for n in numbers), numbers
    sample = orjson.loads(messages[120][1])  # a sample of the fluctuation index: exact
    assert sample["x_actual"] == concat(blocks, "x_actual")[120].tolist()
    assert sample["x_desired"] == concat(blocks, "x_desired")[120].tolist()
    assert "S" not in orjson.loads(messages[39][1]) and "S" in orjson.loads(messages[40][1])


def test_the_writer_s_files_pass_mcap_s_own_checks_and_indexes(recorded):
    """The chunked writer is ours (for zstd's optimal parser): its CRCs, statistics and
    every message index entry checked with mcap's readers, as Foxglove reads them."""
    result, _ = recorded
    with open(result.recording, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        counted: dict[int, int] = {}
        for _schema, channel, _m in reader.iter_messages():
            counted[channel.id] = counted.get(channel.id, 0) + 1
    assert counted == summary.statistics.channel_message_counts
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) >= 2
    with open(result.recording, "rb") as f:
        records = list(StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    checked = 0
    for i, chunk in enumerate(records):
        if not isinstance(chunk, Chunk):
            continue
        raw = zstandard.ZstdDecompressor().decompress(chunk.data)
        assert zlib.crc32(raw) == chunk.uncompressed_crc and len(raw) == chunk.uncompressed_size
        assert sum(isinstance(r, Message) for r in breakup_chunk(chunk)) > 0
        for index in records[i + 1 :]:
            if not isinstance(index, MessageIndex):
                break
            for log_time, offset in index.records:
                assert raw[offset] == 0x05  # a Message record starts there...
                (channel,) = np.frombuffer(raw[offset + 9 : offset + 11], "<u2")
                (at,) = np.frombuffer(raw[offset + 15 : offset + 23], "<u8")
                assert (channel, at) == (index.channel_id, log_time)  # ...of that channel, time
                checked += 1
    assert checked == sum(counted.values())


@pytest.mark.parametrize("shape", [(700,), (700, 3)])
def test_ticks_columns_decode_to_the_numbers_the_messages_hold(rng, shape):
    values = np.cumsum(rng.normal(scale=1e-5, size=shape), axis=0) + 0.3
    values[[3, 50]] = np.nan
    values[7] = np.inf
    values[9] = -1e300  # too large for ticks: kept exact
    values[11] = -0.0
    exact = np.arange(shape[0]) % 10 == 0
    arrays = encode_column("x", values, 8, exact)
    expected = quantized(values, 8)
    expected[exact] = values[exact]
    np.testing.assert_array_equal(decode_column(arrays, "x"), expected)
    assert arrays["x"].dtype.itemsize < 8  # small integers, not float64


def test_a_format_1_recording_still_opens_reads_and_compares_with_format_2(recorded, tmp_path):
    """A file as the format-1 recorder wrote it (tests/recording/v1.py) of the same
    trial: read through the format-1 path exactly as recorded, and compared with the
    format-2 file: the same S, hence no reduction (the golden format-1 files of
    tests/data/golden are read in test_golden.py)."""
    result, blocks = recorded
    old = write_v1(result.recording, blocks, tmp_path / "format1.mcap")
    with Recording.open(old, verify=True) as rec:
        assert rec.metadata["format_version"] == "1"
        assert rec.status == "completed" and rec.problems == [], rec.problems
        assert rec.attachment(fmt.PLAN_ATTACHMENT) is None
        state = rec.state()
        for name in ALL_FIELDS:
            np.testing.assert_array_equal(getattr(state, name), concat(blocks, name), name)
        part = rec.state(1.0, 1.5)
        np.testing.assert_array_equal(part.rods_desired, concat(blocks, "rods_desired")[1000:1500])
    comparison = compare_recordings(old, result.recording)
    assert comparison.a.mean_S == pytest.approx(result.mean_S, rel=1e-12)
    assert comparison.b.mean_S == pytest.approx(result.mean_S, rel=1e-12)
    assert comparison.mean_S_reduction_percent == pytest.approx(0.0, abs=1e-9)
    assert comparison.mean_S_osc_reduction_percent == pytest.approx(0.0, abs=1e-9)
    assert comparison.b.rms_error_m == pytest.approx(comparison.a.rms_error_m, rel=1e-6)
    assert comparison.warnings == compare_recordings(old, old).warnings
