"""What recordings written before S_osc existed lack, recomputed from their samples.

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

import numpy as np

from ..fluctuation import oscillation_index

__all__ = ["lacks_osc", "osc_at_steps"]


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
