"""What a recording says about itself, checked before anything uses it.

A recording's metadata are strings and its ``columns.npz`` is an archive anyone could
have written, so every number is parsed here once, with bounds, and the rest of the
reader uses only the parsed values: a crafted file (a ``rate_hz`` of 'nan', a huge
``start_time_ns``, a ``mean_S`` of 'inf', columns of the wrong shape) is refused or
flagged with a sentence instead of failing later in arithmetic or in JSON encoding.

The ``trial`` record is required: without a valid format, version, start time and
rate nothing in the file can be placed in time, so such a file is NotARecording. The
``trial_end`` record and the columns are only summaries of the messages: when they are
damaged the file is still read (from its messages) and the damage becomes a problem.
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

__all__ = ["TrialFacts", "EndFacts", "parse_trial", "parse_end", "parse_columns", "STATUSES"]

STATUSES = ("completed", "stopped", "aborted", "incomplete")
"""The statuses a trial_end record may give."""
RATE_HZ = (1.0, 1e6)
"""Control rates a recording may claim (wider than any trial can run at)."""
SAMPLE_PERIOD_S = (1e-6, 3600.0)
MAX_STEPS = 10**10
_WHOLE = re.compile(r"^[0-9]{1,19}$")
_COLUMN_WIDTH = {"t": 0, "x_desired": 3, "x_actual": 3, "lambda_norm": 0, "kp": 0, "kd": 0}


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


def _read_member(archive: zipfile.ZipFile, key: str, size: int) -> np.ndarray:
    info = archive.getinfo(f"{key}.npy")
    if info.file_size > size:  # the writer stores the arrays uncompressed
        raise ValueError(f"{key} claims {info.file_size} bytes in a {size}-byte archive")
    with archive.open(info) as member:
        return np.lib.format.read_array(member, allow_pickle=False)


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


def parse_columns(data: bytes, steps: int | None) -> tuple[dict[str, np.ndarray] | None, str]:
    """The columns of a ``columns.npz`` attachment, or None and what is wrong with it.

    Values other than t may be NaN or infinite: a trial aborted for a non-finite state
    records it. Readers of the numbers (comparisons, the API) allow for that.
    """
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
