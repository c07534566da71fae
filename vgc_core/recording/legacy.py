"""Reading older recordings: format 1's messages, and what early format-1 files lack.

Format 1 (vgc-lab before the compact format 2) wrote every /control/state field at
full float64 precision, ``t``, ``ki``, ``rods_desired`` and the vector ``lambda``
included: ``v1_state_columns`` reads such messages. Format 2 readers keep this path so
that every old recording still opens and compares (tests/data/golden holds some).

Files of format version 1 written before the oscillation index was added hold ``S``
in their /control/state messages but no ``S_osc`` (and no ``mean_S_osc`` in
``trial_end``). Such files are not misread by anyone, so the format version did not
change; the reader fills ``S_osc`` in from the recorded errors instead, with the one
definition in ``fluctuation`` and the file's own sampling.

The recomputation works on control-step indices rather than row positions: a damaged
file may have lost chunks, and a window must not span missing samples (it is NaN
there), nor may a step hold the value of a sample more than one sampling period old.
"""

from __future__ import annotations

import math

import numpy as np

from ..fluctuation import oscillation_index

__all__ = ["lacks_osc", "osc_at_steps", "v1_state_columns"]

_V1_VECTORS = {
    "x_desired": 3, "x_actual": 3, "rods_desired": 6, "rods_actual": 6, "voltage": 6,
    "config": 4, "lambda": 3,
}  # fmt: skip
_V1_SCALARS = ("t", "lambda_norm", "kp", "ki", "kd", "S", "S_osc")


def v1_state_columns(rows: list[dict]) -> dict[str, np.ndarray]:
    """The columns of a SampleBlock from decoded format-1 /control/state messages
    (KeyError, TypeError or ValueError for messages that are not control steps)."""
    n = len(rows)
    cols: dict[str, np.ndarray] = {}
    for key, width in _V1_VECTORS.items():
        cols[key] = np.array([r[key] for r in rows], dtype=float).reshape(n, width)
    for key in _V1_SCALARS:
        cols[key] = np.array([r.get(key, math.nan) for r in rows], dtype=float).reshape(n)
    if n and not (np.isfinite(cols["t"]).all() and (np.diff(cols["t"]) >= 0).all()):
        raise ValueError("times are not finite and increasing")
    cols["lambda_vec"] = cols.pop("lambda")
    return cols


def lacks_osc(rows: list[dict]) -> bool:
    """True for /control/state messages of a file written before S_osc: S is there
    somewhere but S_osc nowhere (a newer file writes both from the same sample on)."""
    return any("S" in r for r in rows) and not any("S_osc" in r for r in rows)


def osc_at_steps(steps: np.ndarray, errors: np.ndarray, stride: int, window: int) -> np.ndarray:
    """S_osc at every row, as the control loop holds it: the value of the newest sample
    (a step that is a multiple of ``stride``) at or before the row's step.

    ``steps`` are the rows' control-step indices (increasing), ``errors`` their tracking
    errors (N x 3). NaN where the window is not full of consecutive samples or the
    newest sample is missing.
    """
    steps = np.asarray(steps, dtype=np.int64)
    out = np.full(steps.size, np.nan)
    is_sample = steps % stride == 0
    k = steps[is_sample]
    if k.size < window:
        return out
    s = oscillation_index(np.ascontiguousarray(errors[is_sample], dtype=float), window)
    span = np.full(k.size, -1, dtype=np.int64)
    span[window - 1 :] = k[window - 1 :] - k[: k.size - window + 1]
    s[span != (window - 1) * stride] = np.nan
    which = np.searchsorted(k, steps, side="right") - 1
    held = which >= 0
    fresh = held & (steps - k[np.maximum(which, 0)] < stride)
    out[fresh] = s[which[fresh]]
    return out
