"""What a trial writes: round trip, schemas (ours and Foxglove's), times, chunks."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from tests.recording.conftest import concat
from vgc_core.fluctuation import FluctuationMeter, sample_stride
from vgc_core.recording import (
    TOPIC_ARM,
    TOPIC_LOG,
    TOPIC_PATH,
    TOPIC_STATE,
    Recording,
    compare_recordings,
)
from vgc_core.recording.format import STATE_DECIMALS
from vgc_core.recording.writer import CHUNK_BYTES

ROOT = Path(__file__).resolve().parents[2]
FOXGLOVE = ROOT / ".cache" / "npm" / "node_modules" / "@foxglove" / "schemas"


def test_round_trip_state_is_what_the_loop_produced_at_the_format_s_resolution(recorded):
    """Format 2 keeps each field to its STATE_DECIMALS (tests/recording/test_compact.py
    checks every field against the documented resolution); t, ki, S and S_osc exactly."""
    result, blocks = recorded
    rec = Recording.open(result.recording)
    assert rec.status == "completed" and not rec.incomplete and rec.problems == []
    state = rec.state()
    assert len(state) == result.steps == 3000
    for name in ("t", "ki", "S", "S_osc"):
        np.testing.assert_array_equal(getattr(state, name), concat(blocks, name), err_msg=name)
    for name, decimals in STATE_DECIMALS.items():
        half = 0.5 * 10.0**-decimals * (1 + 1e-6)
        np.testing.assert_allclose(getattr(state, name), concat(blocks, name), rtol=0,
                                   atol=half, err_msg=name)  # fmt: skip


def test_metadata_and_attachments_describe_the_trial(recorded):
    result, _ = recorded
    rec = Recording.open(result.recording)
    meta = rec.metadata
    assert all(isinstance(v, str) for v in meta.values())
    for key in ("controller", "gains", "path", "geometry", "plant", "sample_period_s",
                "software_version", "backend", "rate_hz", "format_version"):  # fmt: skip
        assert key in meta, key
    assert meta["controller"] == "vg" and meta["backend"] == "sim"
    assert json.loads(meta["gains"]) == {"k1": 10500.0, "ki": 19.0, "k2": 0.04}
    assert rec.end["status"] == "completed" and int(rec.end["steps"]) == 3000
    assert float(rec.end["mean_S"]) == result.mean_S
    assert float(rec.end["mean_S_osc"]) == result.mean_S_osc
    path = json.loads(rec.attachment("path.json"))
    assert path["path"]["kind"] == "circle" and path["rate_hz"] == 1000.0
    assert json.loads(rec.attachment("geometry.json"))["platforms_per_module"] == 3


def test_recorded_S_equals_S_recomputed_from_the_recorded_errors(recorded):
    result, _ = recorded
    rec = Recording.open(result.recording)
    state = rec.state()
    meter = FluctuationMeter(sample_stride(1 / rec.rate_hz, rec.sample_period_s))
    np.testing.assert_allclose(meter.update(state.tracking_error), state.S, rtol=1e-12)
    comparison = compare_recordings(rec, rec)
    assert comparison.a.mean_S == pytest.approx(result.mean_S, rel=1e-12)
    assert comparison.mean_S_reduction_percent == 0.0


def _all_messages(path: str):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)  # chunk CRCs checked
        yield from reader.iter_messages(log_time_order=False)


def test_every_message_validates_against_its_own_schema_and_crcs_hold(recorded):
    result, _ = recorded
    counts: dict[str, int] = {}
    validators: dict[int, jsonschema.Draft202012Validator] = {}
    for schema, channel, message in _all_messages(result.recording):
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        if schema.id not in validators:
            doc = json.loads(schema.data)
            assert "$ref" not in schema.data.decode()
            validators[schema.id] = jsonschema.Draft202012Validator(doc)
        validators[schema.id].validate(json.loads(message.data))
        assert message.log_time == message.publish_time and message.log_time > 0
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts[TOPIC_STATE] == 3000
    assert 3 * 30 <= counts[TOPIC_ARM] <= 3 * 50  # 30-50 Hz
    assert counts[TOPIC_PATH] == 3  # once a second
    assert counts[TOPIC_LOG] == 2  # start and end


def _explicit_types(schema: dict, where: str = "") -> list[str]:
    missing = []
    if "properties" in schema:
        for name, sub in schema["properties"].items():
            if "type" not in sub or isinstance(sub["type"], list):
                missing.append(f"{where}.{name}")
            missing += _explicit_types(sub, f"{where}.{name}")
    if "items" in schema:
        missing += _explicit_types(schema["items"], where + "[]")
    return missing


def test_schemas_are_inlined_with_explicit_non_nullable_types():
    from vgc_core.recording.schemas import LOG_SCHEMA, SCENE_UPDATE_SCHEMA, STATE_SCHEMA

    for schema in (STATE_SCHEMA, SCENE_UPDATE_SCHEMA, LOG_SCHEMA):
        assert "$ref" not in json.dumps(schema)
        assert _explicit_types(schema) == []


def _official_schema(name: str) -> dict:
    node = shutil.which("node")
    assert node and FOXGLOVE.is_dir(), (
        "Foxglove's published schemas are a test fixture: run scripts/test (it runs "
        "`npm install --prefix .cache/npm @foxglove/schemas`)"
    )
    script = f"console.log(JSON.stringify(require('{FOXGLOVE}/jsonschema')['{name}']))"
    out = subprocess.run([node, "-e", script], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_foxglove_views_validate_against_foxglove_published_schemas(recorded):
    result, _ = recorded
    official = {
        "foxglove.SceneUpdate": jsonschema.Draft7Validator(_official_schema("SceneUpdate")),
        "foxglove.Log": jsonschema.Draft7Validator(_official_schema("Log")),
    }
    checked = 0
    for schema, _channel, message in _all_messages(result.recording):
        if schema.name in official:
            official[schema.name].validate(json.loads(message.data))
            checked += 1
    assert checked > 100


def test_chunks_are_zstd_and_about_256_kib(recorded):
    result, _ = recorded
    with open(result.recording, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = summary.chunk_indexes
    assert len(chunks) >= 2
    assert all(c.compression == "zstd" for c in chunks)
    assert max(c.uncompressed_size for c in chunks) < CHUNK_BYTES + 64 * 1024


def test_columns_attachment_equals_the_state_messages(recorded, tmp_path):
    result, _ = recorded
    rec = Recording.open(result.recording)
    assert rec.attachment("columns.npz") is not None
    columns = rec.columns()
    state = rec.state()
    np.testing.assert_array_equal(columns["x_actual"], state.x_actual)
    np.testing.assert_array_equal(columns["kd"], state.kd)
    np.testing.assert_array_equal(columns["t"], state.t)
    # a file cut short has no such attachment: the columns come from the messages
    data = Path(result.recording).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    short = Recording.open(cut)
    part = short.columns()
    n = part["t"].size
    assert 0 < n < len(state)
    np.testing.assert_array_equal(part["x_actual"], state.x_actual[:n])


def test_trials_of_different_length_are_aligned_on_path_progress(recorded, tmp_path):
    from tests.recording.conftest import record

    result, _ = recorded
    longer = record(tmp_path, "pid", 4.0)
    comparison = compare_recordings(longer.recording, result.recording)
    assert comparison.aligned_on == "progress"
    for side in ("a", "b"):
        x = comparison.series[side]["x"]
        assert x[0] == 0.0 and x[-1] == pytest.approx(1.0, abs=1e-3)
    same = compare_recordings(result.recording, result.recording)
    assert same.aligned_on == "time" and same.series["a"]["x"][-1] == pytest.approx(2.999)
