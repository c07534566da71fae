"""A hostile recordings folder, planted from one real recording (the seed).

Every kind of damage a recordings folder can hold: links (dangling, out of the folder,
to another recording, in a loop), things that are not files, empty and garbage files,
cuts and bit flips at many offsets, crafted metadata, crafted ``columns.npz`` and
``plan.npz`` attachments (format 2: columns of ticks, ``vgc_core.recording.ticks``), and
names the server cannot serve. The core tests and the server tests
plant the same folder, so both check the same list.

Each planted entry says what the listing must show for it: ``ok`` (a good recording),
``unreadable``, ``incomplete``, ``flagged`` (unreadable or incomplete: what is readable
depends on where the damage fell) or ``absent`` (not a recording name: not listed).
"""

from __future__ import annotations

import io
import os
import shutil
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from vgc_core.recording.format import COLUMN_DECIMALS
from vgc_core.recording.ticks import decode_column, encode_column

MAGIC = b"\x89MCAP0\r\n"
DROP = object()
"""An override value that removes a key (or an attachment)."""
BAD_STATES = ("unreadable", "incomplete")


@dataclass(frozen=True)
class Planted:
    """One entry of the hostile folder and what the listing must say of it."""

    name: str
    """The name as the listing shows it."""
    kind: str
    expect: str


def records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, total length) of every top-level record of an intact file."""
    out, pos = [], len(MAGIC)
    while pos + 9 <= len(data) - len(MAGIC):
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        out.append((pos, data[pos], 9 + length))
        pos += 9 + length
    return out


def flip(data: bytes, offset: int, bit: int = 0) -> bytes:
    """``data`` with one bit flipped."""
    out = bytearray(data)
    out[offset] ^= 1 << bit
    return bytes(out)


def npz(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def deflated(**arrays: np.ndarray) -> bytes:
    """An .npz as the format-2 writer makes them (members deflated)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def seed_attachment(seed: Path, name: str) -> dict[str, np.ndarray]:
    """The arrays of the seed's attachment ``name`` (read with mcap directly)."""
    with open(seed, "rb") as f:
        for a in make_reader(f).iter_attachments():
            if a.name == name:
                with np.load(io.BytesIO(a.data)) as z:
                    return {k: z[k] for k in z.files}
    raise AssertionError(f"the seed has no {name}")


def seed_columns(seed: Path) -> dict[str, np.ndarray]:
    """The seed's columns.npz decoded: t, x_desired, x_actual, lambda_norm, kp, kd."""
    arrays = seed_attachment(seed, "columns.npz")
    return {k: decode_column(arrays, k) for k in COLUMN_DECIMALS}


def encoded(**cols: np.ndarray) -> dict[str, np.ndarray]:
    """Columns as a format-2 columns.npz holds them (``ticks``), at the format's
    resolutions (keys it does not know at 8 decimals)."""
    out: dict[str, np.ndarray] = {}
    for key, values in cols.items():
        out.update(encode_column(key, values, COLUMN_DECIMALS.get(key, 8)))
    return out


def _override(values: dict[str, str], changes: dict | None) -> dict[str, str]:
    out = dict(values)
    for key, value in (changes or {}).items():
        if value is DROP:
            out.pop(key, None)
        else:
            out[key] = value
    return out


def rewrite(seed: Path, out: Path, *, trial=None, end=None, columns=None, plan=None) -> None:
    """Copy ``seed`` into a new, intact MCAP file with crafted metadata or attachments.

    ``trial`` and ``end`` are overrides of the two metadata records ({key: value or
    DROP}), or DROP to leave the record out; ``columns`` and ``plan`` are the new
    columns.npz and plan.npz bytes, or DROP to leave them out. Everything else
    (messages, other attachments) is copied.
    """
    with open(seed, "rb") as f, open(out, "wb") as dst:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = Writer(dst, compression=CompressionType.ZSTD, enable_data_crcs=True)
        w.start(profile="", library="hostile-test")
        schemas = {
            sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()
        }
        channels = {
            cid: w.register_channel(c.topic, c.message_encoding, schemas[c.schema_id])
            for cid, c in summary.channels.items()
        }
        for meta in reader.iter_metadata():
            changes = {"trial": trial, "trial_end": end}.get(meta.name)
            if changes is DROP:
                continue
            w.add_metadata(meta.name, _override(dict(meta.metadata), changes))
        for a in reader.iter_attachments():
            data = {"columns.npz": columns, "plan.npz": plan}.get(a.name)
            if data is DROP:
                continue
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type,
                             a.data if data is None else data)  # fmt: skip
        for _schema, channel, m in reader.iter_messages(log_time_order=True):
            w.add_message(channels[channel.id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()


def _crafted(seed: Path) -> dict[str, dict]:
    """name -> rewrite() arguments and the expected listing status."""
    cols = seed_columns(seed)
    raw = seed_attachment(seed, "columns.npz")
    plan = seed_attachment(seed, "plan.npz")
    n = cols["t"].size

    def with_cols(**changes) -> bytes:
        return npz(**encoded(**_override(cols, changes)))

    def with_raw(**changes) -> bytes:
        """columns.npz with its stored arrays themselves changed."""
        return npz(**_override(raw, changes))

    nan_x = cols["x_actual"].copy()
    nan_x[5] = np.nan
    inf_kp = cols["kp"].copy()
    inf_kp[0] = np.inf
    unreadable = {
        "meta_version_word": {"trial": {"format_version": "one"}},
        "meta_version_float": {"trial": {"format_version": "1.0"}},
        "meta_version_huge": {"trial": {"format_version": "9" * 400}},
        "meta_version_negative": {"trial": {"format_version": "-1"}},
        "meta_no_start": {"trial": {"start_time_ns": DROP}},
        "meta_start_word": {"trial": {"start_time_ns": "soon"}},
        "meta_start_huge": {"trial": {"start_time_ns": "1" + "0" * 30}},
        "meta_no_rate": {"trial": {"rate_hz": DROP}},
        "meta_rate_word": {"trial": {"rate_hz": "fast"}},
        "meta_rate_nan": {"trial": {"rate_hz": "nan"}},
        "meta_rate_inf": {"trial": {"rate_hz": "inf"}},
        "meta_rate_zero": {"trial": {"rate_hz": "0"}},
        "meta_rate_negative": {"trial": {"rate_hz": "-1000"}},
        "meta_rate_huge": {"trial": {"rate_hz": "1e308"}},
        "meta_period_nan": {"trial": {"sample_period_s": "nan"}},
        "meta_period_zero": {"trial": {"sample_period_s": "0"}},
        "meta_period_huge": {"trial": {"sample_period_s": "1e300"}},
        "meta_not_ours": {"trial": {"format": "someone-elses-format"}},
        "meta_none": {"trial": DROP},
    }
    incomplete = {
        "end_steps_word": {"end": {"steps": "many"}},
        "end_steps_huge": {"end": {"steps": "9" * 30}},
        "end_steps_negative": {"end": {"steps": "-5"}},
        "end_mean_nan": {"end": {"mean_S": "nan"}},
        "end_mean_inf": {"end": {"mean_S": "inf"}},
        "end_mean_word": {"end": {"mean_S": "low"}},
        "end_mean_overflow": {"end": {"mean_S": "1e400"}},
        "end_osc_inf": {"end": {"mean_S_osc": "inf"}},
        "end_osc_word": {"end": {"mean_S_osc": "small"}},
        "end_duration_nan": {"end": {"duration_s": "NaN"}},
        "end_duration_inf": {"end": {"duration_s": "-inf"}},
        "end_duration_word": {"end": {"duration_s": "long"}},
        "end_status_odd": {"end": {"status": "<b>exploded</b>"}},
        "end_none": {"end": DROP},
        "cols_not_npz": {"columns": b"hello, not an npz"},
        "cols_missing_key": {"columns": with_cols(kp=DROP)},
        "cols_short_t": {"columns": with_cols(t=cols["t"][:-1])},
        "cols_shape": {"columns": with_cols(x_actual=cols["x_actual"][:, :2])},
        "cols_2d_t": {"columns": with_cols(t=cols["t"].reshape(-1, 1))},
        "cols_text": {"columns": with_raw(t=np.array(["t"] * n))},
        "cols_object": {"columns": with_raw(kd=np.array([None] * n, dtype=object))},
        "cols_empty": {
            "columns": npz(**encoded(**{k: np.zeros((0,) + v.shape[1:]) for k, v in cols.items()}))
        },
        "cols_fewer_than_steps": {"columns": with_cols(**{k: v[:-10] for k, v in cols.items()})},
        "cols_unsorted": {"columns": with_cols(t=cols["t"][::-1].copy())},
        "cols_order_odd": {"columns": with_raw(**{"kp.order": np.array(9)})},
        "cols_decimals_odd": {"columns": with_raw(**{"kd.decimals": np.array(-3)})},
        "cols_rows_odd": {"columns": with_raw(**{"x_actual.rows": np.array([5, -10, 3])})},
        "cols_head_odd": {"columns": with_raw(**{"t.head": np.zeros((7, 2), np.int64)})},
        "cols_ticks_float": {"columns": with_raw(kp=raw["kp"].astype(float))},
        # 20 MB of zeros that deflate to 20 kB: more steps than the file could hold
        "cols_bomb": {"columns": deflated(**_override(raw, {"kd": np.zeros(2 * 10**7, np.int8)}))},
        "plan_not_npz": {"plan": b"not a plan"},
        "plan_missing_key": {"plan": npz(**_override(plan, {"direction": DROP}))},
        "plan_shape": {
            "plan": npz(**encoded(rods_desired=np.zeros((n, 5)), direction=np.zeros((n, 3))))
        },  # fmt: skip
        "plan_absent": {"plan": DROP},
    }
    ok = {  # NaN, infinity and absurd values are data: an aborted trial can record them
        "cols_nan": {"columns": with_cols(x_actual=nan_x)},
        "cols_inf": {"columns": with_cols(kp=inf_kp)},
        "cols_huge": {"columns": with_cols(x_actual=cols["x_actual"] * 1e300)},
        "cols_extra_key": {"columns": with_cols(evil=np.arange(3.0))},
        "cols_absent": {"columns": DROP},
        # a plan longer than any trial that deflates to nothing: only what is read is decoded
        "plan_bomb": {
            "plan": deflated(**_override(plan, {"direction": np.zeros((10**7, 3), np.int8)}))
        },
        "end_no_osc": {"end": {"mean_S_osc": DROP}},  # written before S_osc existed
        "ctl_mathtext": {"trial": {"controller": "$\\frac{1}{$", "path_kind": "$x^$"}},
        "ctl_csv": {"trial": {"controller": 'a,b\n"c', "path_kind": "=cmd()"}},
        "meta_long_text": {"trial": {"backend": "b" * 10_000}},
    }
    out = {}
    for expect, group in (("unreadable", unreadable), ("incomplete", incomplete), ("ok", ok)):
        for name, args in group.items():
            out[name] = {"args": args, "expect": expect}
    return out


def _plain_files(
    seed_bytes: bytes, rng: np.random.Generator, thorough: bool
) -> dict[str, tuple[bytes, str]]:
    """name -> (content, expected status) for files written as bytes. ``thorough``: a
    bit flip at the start, in the length, in the body and at the end of every record;
    else one flip in each kind of record (for the slower end-to-end tests)."""
    size = len(seed_bytes)
    out: dict[str, tuple[bytes, str]] = {
        "good": (seed_bytes, "ok"),
        "empty": (b"", "unreadable"),
        "magic_only": (MAGIC, "unreadable"),
        "garbage": (rng.integers(0, 256, 4096, dtype=np.uint8).tobytes(), "unreadable"),
        "garbage_after_magic": (
            MAGIC + rng.integers(0, 256, 100_000, dtype=np.uint8).tobytes(),
            "unreadable",
        ),
        "zeros": (bytes(65_536), "unreadable"),
        "huge_record_length": (MAGIC + b"\x01" + struct.pack("<Q", 2**62), "unreadable"),
    }
    for cut in (4, 8, 9, 40, 1400, 1500, 3000, size // 4, size // 2, size - 100, size - 8,
                size - 1):  # fmt: skip
        out[f"cut_{cut}"] = (seed_bytes[:cut], "unreadable" if cut < 40 else "flagged")
    offsets = {0, 8, size - 1, size - 8 - 4}  # magic, header, last byte, summary CRC
    kinds_seen: set[int] = set()
    for pos, opcode, length in records(seed_bytes):
        if thorough:
            offsets.update((pos, pos + 1, pos + 9, pos + length // 2, pos + length - 1))
        elif opcode not in kinds_seen:
            kinds_seen.add(opcode)
            offsets.add(pos + length // 2)
    offsets.update(int(x) for x in rng.integers(0, size, 12 if thorough else 4))
    for off in sorted(offsets):
        out[f"flip_{off}"] = (flip(seed_bytes, off, int(rng.integers(0, 8))), "flagged")
    return out


def plant(
    folder: Path, seed: Path, outside: Path, *, rng_seed: int = 1234, thorough: bool = True
) -> list[Planted]:
    """Fill ``folder`` with the hostile entries; ``outside`` is a recording outside it."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(rng_seed)
    seed_bytes = seed.read_bytes()
    planted: list[Planted] = []

    def add(stem: str, kind: str, expect: str, make: Callable[[Path], None]) -> None:
        make(folder / f"{stem}.mcap")
        planted.append(Planted(f"{stem}.mcap", kind, expect))

    for stem, (content, expect) in _plain_files(seed_bytes, rng, thorough).items():
        add(stem, stem, expect, lambda p, c=content: p.write_bytes(c))
    for stem, spec in _crafted(seed).items():
        add(stem, stem, spec["expect"], lambda p, a=spec["args"]: rewrite(seed, p, **a))
    add("link_dangling", "dangling link", "unreadable",
        lambda p: p.symlink_to(folder / "no-such-target.mcap"))  # fmt: skip
    add("link_outside", "link out of the folder", "unreadable", lambda p: p.symlink_to(outside))
    add("link_inside", "link to another recording", "unreadable",
        lambda p: p.symlink_to("good.mcap"))  # fmt: skip
    add("link_loop", "link to itself", "unreadable", lambda p: p.symlink_to(p.name))
    add("a_folder", "folder named .mcap", "unreadable", lambda p: p.mkdir())
    add("fifo", "named pipe", "unreadable", lambda p: os.mkfifo(p))
    root = os.geteuid() == 0  # root reads a chmod 000 file anyway
    add("no_permission", "chmod 000", "ok" if root else "unreadable",
        lambda p: (shutil.copyfile(seed, p), p.chmod(0)))  # fmt: skip
    (folder / "has space.mcap").write_bytes(seed_bytes)
    planted.append(Planted("has space.mcap", "name with a space", "unreadable"))
    (folder / ("n" * 250 + ".mcap")).write_bytes(seed_bytes)
    planted.append(Planted("n" * 250 + ".mcap", "name too long", "unreadable"))
    with open(os.path.join(os.fsencode(folder), b"\xff\xfe.mcap"), "wb") as f:
        f.write(seed_bytes)
    planted.append(Planted("\\xff\\xfe.mcap", "name not UTF-8", "unreadable"))
    for name in (".hidden.mcap", "notes.txt", "UPPER.MCAP"):
        (folder / name).write_bytes(seed_bytes)
        planted.append(Planted(name, "not a recording name", "absent"))
    return planted


def restore_permissions(folder: Path) -> None:
    """Let pytest remove the folder afterwards."""
    target = folder / "no_permission.mcap"
    if target.exists():
        target.chmod(0o644)
