"""What a recording says about itself, checked before anything uses it.

A recording's metadata are strings and its ``columns.npz`` and ``plan.npz`` are
archives anyone could have written, so every number is parsed here once, with bounds, and the rest of the
reader uses only the parsed values: a crafted file (a ``rate_hz`` of 'nan', a huge
``start_time_ns``, a ``mean_S`` of 'inf', columns of the wrong shape) is refused or
flagged with a sentence instead of failing later in arithmetic or in JSON encoding.

The ``trial`` record is required: without a valid format, version, start time and
rate nothing in the file can be placed in time, so such a file is NotARecording. The
``trial_end`` record and the columns are only summaries of the messages: when they are
damaged the file is still read (from its messages) and the damage becomes a problem.
A format-2 file's ``plan.npz`` holds what its messages leave out (the plan's rod
lengths and direction); without it those are NaN and that is a problem too.
"""

from __future__ import annotations

import io
import math
import re
import zipfile
from dataclasses import dataclass

import numpy as np

from ..errors import NotARecording
from . import format as fmt
from .ticks import decode_column

__all__ = [
    "TrialFacts", "EndFacts", "parse_trial", "parse_end", "parse_columns", "parse_plan",
    "plan_problem", "rows_limit", "STATUSES",
]  # fmt: skip

STATUSES = ("completed", "stopped", "aborted", "incomplete")
"""The statuses a trial_end record may give."""
RATE_HZ = (1.0, 1e6)
"""Control rates a recording may claim (wider than any trial can run at)."""
SAMPLE_PERIOD_S = (1e-6, 3600.0)
MAX_STEPS = 10**10
_WHOLE = re.compile(r"^[0-9]{1,19}$")
_COLUMN_WIDTH = {"t": 0, "x_desired": 3, "x_actual": 3, "lambda_norm": 0, "kp": 0, "kd": 0}
_PLAN_WIDTH = {"rods_desired": 6, "direction": 3}
_DEFLATE_RATIO = 1100
"""More than deflate's largest ratio (about 1032:1): a member claiming more is a lie."""


def _shown(value: object) -> str:
    """A value for a message: quoted, and short even when the file holds megabytes."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "...'"


def _whole(text: str | None, hi: int) -> int | None:
    """A whole number 0..hi written in decimal digits, else None."""
    if not isinstance(text, str) or not _WHOLE.match(text):
        return None
    value = int(text)
    return value if value <= hi else None


def _real(text: str | None, lo: float, hi: float) -> float | None:
    """A finite number in [lo, hi], else None."""
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return None
    return value if math.isfinite(value) and lo <= value <= hi else None


@dataclass(frozen=True)
class TrialFacts:
    """The parsed numbers of a ``trial`` record."""

    version: int
    start_time_ns: int
    rate_hz: float
    sample_period_s: float


def parse_trial(meta: dict[str, str], name: str) -> TrialFacts:
    """The numbers of the ``trial`` record; NotARecording names the first bad key."""
    if meta.get("format") != fmt.FORMAT_NAME:
        raise NotARecording(
            f"{name} is an MCAP file but not a vgc-lab recording (no 'trial' metadata "
            f"with format {fmt.FORMAT_NAME})"
        )
    raw_version = meta.get("format_version", "0")
    if not raw_version.isascii() or not raw_version.isdigit():
        raise NotARecording(
            f"{name} is not readable: its trial metadata has format_version "
            f"{_shown(raw_version)}, not a whole number"
        )
    short = len(raw_version.lstrip("0")) <= 9
    version = int(raw_version) if short else fmt.FORMAT_VERSION + 1
    if version > fmt.FORMAT_VERSION:
        raise NotARecording(
            f"{name} has recording format {_shown(raw_version)}; this vgc-lab reads up to "
            f"format {fmt.FORMAT_VERSION}: upgrade vgc-lab"
        )
    start = _whole(meta.get("start_time_ns"), 2**63 - 1)
    rate = _real(meta.get("rate_hz"), *RATE_HZ)
    period = _real(meta.get("sample_period_s", "0.01"), *SAMPLE_PERIOD_S)
    for key, value, allowed in (
        ("start_time_ns", start, "a whole number of nanoseconds"),
        ("rate_hz", rate, f"a rate from {RATE_HZ[0]:g} to {RATE_HZ[1]:g} Hz"),
        ("sample_period_s", period, f"a period from {SAMPLE_PERIOD_S[0]:g} to "
                                    f"{SAMPLE_PERIOD_S[1]:g} s"),
    ):  # fmt: skip
        if value is None:
            given = f"no {key}" if key not in meta else f"{key} = {_shown(meta[key])}"
            raise NotARecording(
                f"{name} is not readable: its trial metadata has {given}, expected {allowed}"
            )
    return TrialFacts(version, start, rate, period)  # type: ignore[arg-type]


@dataclass(frozen=True)
class EndFacts:
    """The parsed values of a ``trial_end`` record (None where absent or bad)."""

    status: str
    steps: int | None = None
    duration_s: float | None = None
    mean_S: float | None = None
    mean_S_osc: float | None = None
    """None also for files written before S_osc existed (the key is absent)."""


def parse_end(end: dict[str, str], name: str) -> tuple[EndFacts, list[str]]:
    """The values of a ``trial_end`` record and a sentence for each bad one."""
    problems = []
    status = end.get("status", "")
    if status not in STATUSES:
        problems.append(f"its trial_end record has status {_shown(status)}, not one of "
                        f"{', '.join(STATUSES)}")  # fmt: skip
        status = "incomplete"
    steps = _whole(end.get("steps"), MAX_STEPS)
    if steps is None and end.get("steps"):
        problems.append(f"its trial_end record has steps = {_shown(end['steps'])}, "
                        "not a whole number")  # fmt: skip
    values: dict[str, float | None] = {}
    for key in ("duration_s", "mean_S", "mean_S_osc"):
        raw = end.get(key, "")
        values[key] = _real(raw, 0.0, math.inf) if raw else None
        if raw and values[key] is None:
            problems.append(f"its trial_end record has {key} = {_shown(raw)}, "
                            "not a finite number >= 0")  # fmt: skip
    facts = EndFacts(status, steps, values["duration_s"], values["mean_S"], values["mean_S_osc"])
    return facts, problems


def _header(member, key: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """Shape, Fortran order and dtype of the .npy ``member`` (its data not read)."""
    version = np.lib.format.read_magic(member)
    if version not in ((1, 0), (2, 0)):
        raise ValueError(f"{key} is .npy version {version}")
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(member)
    return np.lib.format.read_array_header_2_0(member)


def _read_member(
    archive: zipfile.ZipFile, key: str, size: int, rows: int | None = None, cut: bool = False
) -> np.ndarray:
    """Array ``key`` of an archive of ``size`` bytes, refusing sizes the archive cannot
    hold (format 1 stores its arrays uncompressed; format 2 deflates them) before
    anything is allocated for it. Format 2's arrays deflate well, so what a member
    claims is also held to ``rows`` rows: more is an error, or with ``cut`` only the
    first ``rows`` are read."""
    info = archive.getinfo(f"{key}.npy")
    most = size if info.compress_type == zipfile.ZIP_STORED else _DEFLATE_RATIO * size
    if info.file_size > most:
        raise ValueError(f"{key} claims {info.file_size} bytes in a {size}-byte archive")
    with archive.open(info) as member:
        shape, fortran, dtype = _header(member, key)
        if dtype.hasobject or math.prod(shape) * dtype.itemsize > info.file_size:
            raise ValueError(f"{key} claims more than it holds")
        if rows is not None and shape and shape[0] > rows:
            if not cut or fortran:
                raise ValueError(f"{key} claims {shape[0]} rows, more than the file holds")
            kept = (rows, *shape[1:])
            data = member.read(math.prod(kept) * dtype.itemsize)
            if len(data) != math.prod(kept) * dtype.itemsize:
                raise ValueError(f"{key} ends before its first {rows} rows")
            return np.frombuffer(data, dtype=dtype).reshape(kept).copy()
    with archive.open(info) as member:
        return np.lib.format.read_array(member, allow_pickle=False)


def _read_arrays(
    data: bytes, keys: list[str], rows: int | None = None, cut: bool = False
) -> dict[str, np.ndarray]:
    """Arrays ``keys`` of the .npz ``data``; KeyError naming the first missing one."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        names = set(archive.namelist())
        missing = [k for k in keys if f"{k}.npy" not in names]
        if missing:
            raise KeyError(", ".join(missing))
        return {k: _read_member(archive, k, len(data), rows, cut) for k in keys}


def _ticks_keys(columns) -> list[str]:
    parts = ("", ".head", ".order", ".decimals", ".rows", ".exact")
    return [f"{c}{part}" for c in columns for part in parts]


def _decoded(
    data: bytes, columns, rows: int | None, cut: bool = False
) -> tuple[dict[str, np.ndarray] | None, str]:
    """Format-2 columns ``columns`` of the .npz ``data`` (``ticks``), or None and why
    not; at most ``rows`` rows (see ``_read_member``)."""
    try:
        arrays = _read_arrays(data, _ticks_keys(columns), rows, cut)
    except KeyError as err:
        return None, f"lacks the column(s) {err.args[0]}"
    except Exception as err:  # noqa: BLE001 - any damage to the archive means the same
        return None, f"is not a readable .npz archive ({type(err).__name__})"
    try:
        if cut:  # a prefix: the exact values of rows beyond it go too
            arrays = _prefix(arrays, columns, rows)
        return {k: decode_column(arrays, k) for k in columns}, ""
    except ValueError as err:
        return None, str(err)


def _prefix(arrays: dict[str, np.ndarray], columns, rows: int | None) -> dict[str, np.ndarray]:
    """``arrays`` without exact values for rows at or after ``rows``."""
    if rows is None:
        return arrays
    out = dict(arrays)
    for key in columns:
        steps = arrays[f"{key}.rows"]
        if steps.ndim != 1 or steps.dtype.kind != "i":
            continue  # decode_column says what is wrong
        keep = int(np.count_nonzero(np.cumsum(steps.astype(np.int64)) < rows))
        out[f"{key}.rows"], out[f"{key}.exact"] = steps[:keep], arrays[f"{key}.exact"][:keep]
    return out


def _column_problem(cols: dict[str, np.ndarray], steps: int | None) -> str | None:
    """Why these arrays cannot be a trial's columns, or None."""
    n = cols["t"].shape[0] if cols["t"].ndim else 0
    for key, width in _COLUMN_WIDTH.items():
        a = cols[key]
        if a.dtype.kind not in "fiu":
            return f"has {key} of type {a.dtype}, not numbers"
        if a.shape != ((n, width) if width else (n,)):
            return f"has {key} of shape {a.shape}, not ({n}{f', {width}' if width else ''})"
    if steps is not None and n != steps:
        return f"has {n} rows for a trial of {steps} steps"
    t = cols["t"]
    if not np.isfinite(t).all() or (n > 1 and (np.diff(t) < 0).any()):
        return "has times t that are not finite and increasing"
    return None


def parse_columns(
    data: bytes, steps: int | None, version: int = fmt.FORMAT_VERSION, rows: int | None = None
) -> tuple[dict[str, np.ndarray] | None, str]:
    """The columns of a ``columns.npz`` attachment of a file of format ``version``, or
    None and what is wrong with it. ``rows`` bounds what format 2's compressed arrays
    may claim: a file holds a 16-byte message index entry per step, so a file of N bytes
    holds at most N / 16 steps (``rows_limit``).

    Values other than t may be NaN or infinite: a trial aborted for a non-finite state
    records it. Readers of the numbers (comparisons, the API) allow for that.
    """
    if version >= 2:
        cols, why = _decoded(data, list(fmt.COLUMNS), rows)
        if cols is None:
            return None, why
        bad = _column_problem(cols, steps)
        return (None, bad) if bad else (cols, "")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            names = set(archive.namelist())
            missing = [k for k in fmt.COLUMNS if f"{k}.npy" not in names]
            if missing:
                return None, f"lacks the column(s) {', '.join(missing)}"
            cols = {k: _read_member(archive, k, len(data)) for k in fmt.COLUMNS}
    except Exception as err:  # noqa: BLE001 - any damage to the archive means the same
        return None, f"is not a readable .npz archive ({type(err).__name__})"
    problem = _column_problem(cols, steps)
    if problem is not None:
        return None, problem
    return {k: np.asarray(v, dtype=float) for k, v in cols.items()}, ""


def rows_limit(size_bytes: int) -> int:
    """Most control steps a recording of ``size_bytes`` can hold (see parse_columns)."""
    return size_bytes // 16 + 16


def plan_problem(data: bytes) -> str:
    """What is wrong with a ``plan.npz`` attachment that its headers show ("" if
    nothing): the arrays are not decoded (the listing calls this for every file)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            names = set(archive.namelist())
            missing = [k for k in _ticks_keys(_PLAN_WIDTH) if f"{k}.npy" not in names]
            if missing:
                return f"lacks the column(s) {', '.join(missing)}"
            for key in _PLAN_WIDTH:
                info = archive.getinfo(f"{key}.npy")
                if info.file_size > _DEFLATE_RATIO * len(data):
                    return f"claims {info.file_size} bytes for {key} in {len(data)}"
                with archive.open(info) as member:
                    shape, _fortran, dtype = _header(member, key)
                if dtype.kind != "i" or len(shape) != 2 or shape[1] != _PLAN_WIDTH[key]:
                    return f"has {key} of type {dtype} and shape {shape}, not ticks"
    except Exception as err:  # noqa: BLE001 - any damage to the archive means the same
        return f"is not a readable .npz archive ({type(err).__name__})"
    return ""


def parse_plan(data: bytes, rows: int | None = None) -> tuple[dict[str, np.ndarray] | None, str]:
    """rods_desired (N x 6) and direction (N x 3) of a ``plan.npz`` attachment, or None
    and what is wrong with it; only its first ``rows`` rows (a plan is longer than a
    trial stopped early: the rest is not needed)."""
    cols, problem = _decoded(data, list(_PLAN_WIDTH), rows, cut=True)
    if cols is None:
        return None, problem
    n = cols["rods_desired"].shape[0]
    for key, width in _PLAN_WIDTH.items():
        if cols[key].shape != (n, width):
            return None, f"has {key} of shape {cols[key].shape}, not ({n}, {width})"
    return cols, ""
