"""Numbers at a fixed resolution: rounding, and columns stored as integer ticks.

A value kept to ``decimals`` decimal places in SI units is the double nearest to
``ticks / 10**decimals`` with ``ticks = rint(value * 10**decimals)``. Such a double
prints (shortest round-trip, as orjson writes it) as the decimal ``ticks`` with the
point shifted, and parses back to itself; so a JSON message and a column of ticks
decoded here give bit-identical numbers. Values that cannot be held that way stay
exact: NaN and infinities (an aborted trial can record them) and magnitudes of 2**50
ticks or more (where a double's spacing approaches the resolution).

Columns (``columns.npz``, ``plan.npz``) are stored as ticks differenced once, twice or
three times (whichever deflates smallest: a smooth signal's higher differences are
small, a chattering one's grow) in the smallest integer type that holds them; such
small integers deflate (np.savez_compressed) to about a byte a value or less. Rows whose value must stay exact
(the values above, and rows the writer asks for, like the tracking error's samples) are
kept as float64 beside them and replace the decoded values there.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping

import numpy as np

__all__ = ["quantized", "encode_column", "decode_column", "MAX_DECIMALS", "MAX_ORDER"]

_TICK_LIMIT = float(2**50)
MAX_DECIMALS = 15
"""Finest resolution a column may claim (anything finer is a crafted file)."""
MAX_ORDER = 3
"""Most differences a column may be stored as."""
_TRIAL_ROWS = 20_000
"""Rows of a column deflated (fast) to choose its order."""
_INT_TYPES = (np.int8, np.int16, np.int32, np.int64)


def _exact_rows(scaled: np.ndarray) -> np.ndarray:
    """Rows (axis 0) holding a value that ticks cannot represent."""
    bad = ~(np.abs(scaled) < _TICK_LIMIT)  # NaN compares False: kept exact
    return bad.any(axis=tuple(range(1, bad.ndim))) if bad.ndim > 1 else bad


def quantized(values: np.ndarray, decimals: int | None) -> np.ndarray:
    """``values`` rounded to ``decimals`` decimal places (a new float64 array); values
    that ticks cannot hold, and everything when ``decimals`` is None, unchanged. -0.0
    becomes 0.0 (it would print as "-0.0" and cost a character)."""
    v = np.asarray(values, dtype=float)
    if decimals is None:
        return v.copy()
    scale = 10.0**decimals
    scaled = v * scale
    with np.errstate(invalid="ignore"):
        out = np.rint(scaled) / scale + 0.0
        keep = ~(np.abs(scaled) < _TICK_LIMIT)
    out[keep] = v[keep]
    return out


def _held_ticks(scaled: np.ndarray) -> np.ndarray:
    """rint(scaled) as int64, the previous row's tick where a value cannot be one (its
    exact value replaces it anyway): a NaN must not become a jump that widens the
    integer type of the whole column."""
    with np.errstate(invalid="ignore"):
        ok = np.abs(scaled) < _TICK_LIMIT
    ticks = np.where(ok, np.rint(np.where(ok, scaled, 0.0)), 0.0).astype(np.int64)
    if ok.all() or not ticks.size:
        return ticks
    rows = np.arange(ticks.shape[0]).reshape(-1, *([1] * (ticks.ndim - 1)))
    last = np.maximum.accumulate(np.where(ok, rows, 0), axis=0)
    return np.take_along_axis(ticks, last, axis=0)


def _narrow(ints: np.ndarray) -> np.ndarray:
    """``ints`` in the smallest integer type that holds them."""
    top = int(np.abs(ints).max()) if ints.size else 0
    return ints.astype(next(t for t in _INT_TYPES if top <= np.iinfo(t).max))


def _deflated_size(ints: np.ndarray) -> int:
    """Bytes of the first rows of ``ints``, narrowed and deflated fast: what chooses a
    column's order (the fewest differences do not always deflate best)."""
    return len(zlib.compress(_narrow(ints[:_TRIAL_ROWS]).tobytes(), 1))


def encode_column(
    name: str, values: np.ndarray, decimals: int, exact: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """The arrays that store column ``name`` (rows along axis 0) at ``decimals``: its
    ticks differenced ``name.order`` times, the first ``order`` rows (which hold the
    starting values) as int64 in ``name.head`` and the rest in ``name``; the resolution
    (``name.decimals``); and the rows kept exact (``name.exact``, their indices as
    differences in ``name.rows``: a stride is a run of equal small numbers): those that
    ticks cannot hold and the boolean mask ``exact``."""
    v = np.asarray(values, dtype=float)
    scaled = v * 10.0**decimals
    special = _exact_rows(scaled)
    target = quantized(v, decimals)  # what a message of these values holds
    if exact is not None:
        mask = np.asarray(exact, dtype=bool)
        special = special | mask
        target[mask] = v[mask]
    ticks = _held_ticks(scaled)
    tries = [np.diff(ticks, n=k, axis=0, prepend=np.zeros((k, *ticks.shape[1:]), np.int64))
             for k in range(1, MAX_ORDER + 1)]  # fmt: skip
    order = 1 + min(range(MAX_ORDER), key=lambda k: _deflated_size(tries[k][k + 1 :]))
    head, body = tries[order - 1][:order], tries[order - 1][order:]
    rows = np.flatnonzero(special)
    steps = _narrow(np.diff(rows, prepend=0))
    return {
        name: _narrow(body),
        f"{name}.head": head,
        f"{name}.order": np.array(order, dtype=np.int64),
        f"{name}.decimals": np.array(decimals, dtype=np.int64),
        f"{name}.rows": steps,
        f"{name}.exact": target[rows],
    }


def decode_column(arrays: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    """Column ``name`` from the arrays ``encode_column`` wrote (read from a file:
    ValueError with what is wrong when they do not fit together)."""
    body, head = arrays[name], arrays[f"{name}.head"]
    order, decimals = arrays[f"{name}.order"], arrays[f"{name}.decimals"]
    steps, exact = arrays[f"{name}.rows"], arrays[f"{name}.exact"]
    if steps.ndim != 1 or steps.dtype.kind != "i" or (steps.size and steps.min() < 0):
        raise ValueError(f"has exact rows of {name} that are not increasing row numbers")
    rows = np.cumsum(steps.astype(np.int64))
    if order.shape != () or order.dtype.kind != "i" or not 1 <= order <= MAX_ORDER:
        raise ValueError(f"has {name} differenced other than 1 to {MAX_ORDER} times")
    if decimals.shape != () or decimals.dtype.kind != "i" or not 0 <= decimals <= MAX_DECIMALS:
        raise ValueError(f"has a resolution for {name} that is not 0 to {MAX_DECIMALS} decimals")
    if body.dtype.kind != "i" or body.ndim not in (1, 2) or head.dtype.kind != "i":
        raise ValueError(f"has {name} of type {body.dtype} and shape {body.shape}, not ticks")
    if head.shape[1:] != body.shape[1:] or (body.shape[0] and head.shape[0] != int(order)):
        raise ValueError(f"has starting values of {name} that do not fit its ticks")
    d2 = np.concatenate([head.astype(np.int64), body.astype(np.int64)])
    if exact.shape != (rows.size, *d2.shape[1:]):
        raise ValueError(f"has exact rows of {name} that do not fit its ticks")
    if rows.size and (rows.min() < 0 or rows.max() >= d2.shape[0]):
        raise ValueError(f"has exact rows of {name} outside its {d2.shape[0]} rows")
    ticks = d2
    for _ in range(int(order)):
        ticks = np.cumsum(ticks, axis=0)
    values = ticks / 10.0 ** int(decimals)
    values[rows] = np.asarray(exact, dtype=float)
    return values
