"""Format-1 recordings written as vgc-lab wrote them before format 2, for the tests of
the reader's format-1 path.

``write_v1`` turns a format-2 recording and the trial's own SampleBlocks into the file
the format-1 recorder would have written: every /control/state field at full float64
precision (``t``, ``ki``, ``rods_desired`` and the vector ``lambda`` included), the
format-1 state schema, float64 columns in an uncompressed columns.npz, no plan.npz,
``format_version`` 1, mcap's own writer with 256 KiB zstd chunks and data CRCs.
Metadata, the path and geometry attachments and the /viz and /log messages are copied
(format 2 changed only their numbers' precision). ``with_osc=False`` gives a file of
the format-1 recorder from before S_osc existed (no S_osc, no mean_S_osc).
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import orjson
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from vgc_core.recording import TOPIC_STATE
from vgc_core.recording.schemas import STATE_SCHEMA_NAME

__all__ = ["write_v1", "V1_STATE_SCHEMA"]

_FIELDS = (
    ("x_desired", "x_desired"), ("x_actual", "x_actual"), ("rods_desired", "rods_desired"),
    ("rods_actual", "rods_actual"), ("voltage", "voltage"), ("config", "config"),
    ("lambda", "lambda_vec"),
)  # fmt: skip
_COLUMNS = ("t", "x_desired", "x_actual", "lambda_norm", "kp", "kd")


def _num(description: str) -> dict:
    return {"type": "number", "description": description}


def _vec(n: int, description: str) -> dict:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n,
            "description": description}  # fmt: skip


V1_STATE_SCHEMA = {
    "title": STATE_SCHEMA_NAME,
    "description": "One control step of a vgc-lab trial (SI units).",
    "type": "object",
    "properties": {
        "t": _num("time since trial start, s"),
        "x_desired": _vec(3, "desired tip position, m"),
        "x_actual": _vec(3, "measured tip position, m"),
        "rods_desired": _vec(6, "desired rod lengths, m"),
        "rods_actual": _vec(6, "measured rod lengths, m"),
        "voltage": _vec(6, "motor voltages sent, V"),
        "config": _vec(4, "configuration [alpha1, beta1, alpha2, beta2], rad"),
        "lambda": _vec(3, "velocity sensitivity Lambda (Eq. 8)"),
        "lambda_norm": _num("|Lambda|"),
        "kp": _num("proportional gain used, V/m"),
        "ki": _num("integral gain used, V/(m s)"),
        "kd": _num("derivative gain used, V s/m"),
        "S": _num("fluctuation index at this step, m^2; absent until defined"),
        "S_osc": _num("oscillation index at this step, m^2; absent until defined"),
    },
    "required": [
        "t",
        "x_desired",
        "x_actual",
        "rods_desired",
        "rods_actual",
        "voltage",
        "config",
        "lambda",
        "lambda_norm",
        "kp",
        "ki",
        "kd",
    ],  # fmt: skip
}
"""The /control/state schema of format 1 (S_osc removed for files from before it)."""


def _payloads(blocks, with_osc: bool) -> list[tuple[int, float, bytes]]:
    """(step, t, message) of every row, encoded as format 1 encoded them."""
    out = []
    for block in blocks:
        cols = {name: getattr(block, attr).tolist() for name, attr in _FIELDS}
        t, lam = block.t.tolist(), block.lambda_norm.tolist()
        kp, ki, kd = block.kp.tolist(), block.ki.tolist(), block.kd.tolist()
        s, s_osc = block.S.tolist(), block.S_osc.tolist()
        for i in range(len(t)):
            msg = {"t": t[i], **{name: cols[name][i] for name, _ in _FIELDS},
                   "lambda_norm": lam[i], "kp": kp[i], "ki": ki[i], "kd": kd[i]}  # fmt: skip
            if not math.isnan(s[i]):
                msg["S"] = s[i]
            if with_osc and not math.isnan(s_osc[i]):
                msg["S_osc"] = s_osc[i]
            out.append((block.first + i, t[i], orjson.dumps(msg)))
    return out


def _columns_npz(blocks) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **{k: np.concatenate([getattr(b, k) for b in blocks]) for k in _COLUMNS})
    return buf.getvalue()


def write_v1(source: str | Path, blocks, out: Path, *, with_osc: bool = True) -> Path:
    """The format-1 file of the trial recorded in ``source`` (format 2), whose loop
    produced ``blocks``."""
    schema = json.loads(json.dumps(V1_STATE_SCHEMA))
    if not with_osc:
        del schema["properties"]["S_osc"]
    with open(source, "rb") as f, open(out, "wb") as dst:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = Writer(dst, chunk_size=256 * 1024, compression=CompressionType.ZSTD,
                   enable_data_crcs=True)  # fmt: skip
        w.start(profile="", library="vgc-lab 0.1 (format 1)")
        schemas = {}
        for sid, s in summary.schemas.items():
            data = json.dumps(schema).encode() if s.name == STATE_SCHEMA_NAME else s.data
            schemas[sid] = w.register_schema(s.name, s.encoding, data)
        channels = {cid: w.register_channel(c.topic, c.message_encoding, schemas[c.schema_id])
                    for cid, c in summary.channels.items()}  # fmt: skip
        start_ns = 0
        for meta in reader.iter_metadata():
            values = dict(meta.metadata)
            if meta.name == "trial":
                values["format_version"] = "1"
                start_ns = int(values["start_time_ns"])
            if meta.name == "trial_end" and not with_osc:
                values.pop("mean_S_osc", None)
            w.add_metadata(meta.name, values)
        for a in reader.iter_attachments():
            if a.name == "plan.npz":
                continue
            data = _columns_npz(blocks) if a.name == "columns.npz" else a.data
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, data)
        state_id = next(cid for cid, c in summary.channels.items() if c.topic == TOPIC_STATE)
        others = [(m.log_time, channels[c.id], m) for _s, c, m
                  in reader.iter_messages(log_time_order=True) if c.id != state_id]  # fmt: skip
        states = [(start_ns + int(round(t * 1e9)), step, data)
                  for step, t, data in _payloads(blocks, with_osc)]  # fmt: skip
        merged = sorted([(ns, 0, i) for i, (ns, _, _) in enumerate(states)]
                        + [(ns, 1, i) for i, (ns, _, _) in enumerate(others)])  # fmt: skip
        for ns, kind, i in merged:
            if kind == 0:
                _ns, step, data = states[i]
                w.add_message(channels[state_id], ns, data, ns, step)
            else:
                _ns, cid, m = others[i]
                w.add_message(cid, m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    return out
