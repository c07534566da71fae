"""When a comparison of two trials is not like for like, it says so, in sentences.

A mean-S reduction of VG against PID is read as "varying the gains with |Lambda|
suppresses oscillation". Two things can make that reading wrong, and both are
measurable from the trials themselves:

* **Stiffness.** If B ran with a much higher mean kp (or kd) than A, B's lower S is
  mostly that of a stiffer servo; a fixed PID at B's mean gains is the control trial.
  ``gain_ratio`` is B's mean over A's; beyond ``GAIN_TOLERANCE`` either way it warns.
* **Lag.** S (Eq. 17) is the error's variance inside a short window; on a smooth lag
  that variance is the slope of the lag, not oscillation. S_osc removes each window's
  straight-line trend; when S_osc is under ``LAG_SHARE_OSC`` of S, S is mostly slope,
  and the comparison should be read on S_osc.

Plus the plain ones: different paths, a trial that did not complete.
"""

from __future__ import annotations

import math

from ..reduction import format_ratio, reduction_percent

__all__ = ["GAIN_TOLERANCE", "LAG_SHARE_OSC", "gain_ratio", "warnings_for"]

GAIN_TOLERANCE = 1.25
"""B's mean gain more than 25 % above or below A's is not like for like."""
LAG_SHARE_OSC = 0.1
"""S_osc under 10 % of S: S is at least 90 % the slope of a smooth lag."""


def _ratio(b: float | None, a: float | None) -> float | None:
    if a is None or b is None or not a or not math.isfinite(a) or not math.isfinite(b):
        return None
    value = b / a
    return value if math.isfinite(value) else None


def gain_ratio(a, b) -> dict[str, float | None]:
    """``{"kp": B's mean kp / A's, "kd": ...}`` for two ``TrialStats`` (None where a
    mean is missing or zero)."""
    return {"kp": _ratio(b.kp.mean, a.kp.mean), "kd": _ratio(b.kd.mean, a.kd.mean)}


def _times(ratio: float) -> str:
    return format_ratio(ratio) if ratio >= 1 else f"{ratio:.2g}\u00d7"


def warnings_for(a, b, aligned_on: str) -> list[str]:
    """The caveats of "B against A" for two ``TrialStats``, most important first."""
    out: list[str] = []
    ratios = gain_ratio(a, b)
    off = {k: r for k, r in ratios.items() if r is not None
           and not 1 / GAIN_TOLERANCE <= r <= GAIN_TOLERANCE}  # fmt: skip
    if off:
        parts = [f"B's mean {k} is {_times(r)} A's" for k, r in off.items()]
        out.append(
            "; ".join(parts) + ": the difference is mostly stiffness, not the variation "
            "of the gains (run a PID at B's mean gains as the control trial)"
        )
    shares = [s.mean_S_osc / s.mean_S for s in (a, b)
              if s.mean_S and s.mean_S_osc is not None]  # fmt: skip
    if len(shares) == 2 and max(shares) < LAG_SHARE_OSC:
        lag = 100.0 * (1.0 - max(shares))
        out.append(
            f"S is at least {min(lag, 99.9):.1f} % lag slope here (S_osc is "
            f"{100 * shares[0]:.2g} % of S for A, {100 * shares[1]:.2g} % for B): compare "
            "S_osc, which measures oscillation"
        )
    red_s = reduction_percent(a.mean_S, b.mean_S)
    red_osc = reduction_percent(a.mean_S_osc, b.mean_S_osc)
    if red_s is not None and red_osc is not None and (red_s > 0) != (red_osc > 0):
        lower, higher = ("S", "S_osc") if red_s > 0 else ("S_osc", "S")
        out.append(f"B has the lower mean {lower} but the higher mean {higher}: "
                   "S and S_osc disagree on which trial fluctuates less")  # fmt: skip
    if a.path_kind != b.path_kind:
        out.append(f"A ran a {a.path_kind or 'unknown'} path and B a "
                   f"{b.path_kind or 'unknown'}: not the same task")  # fmt: skip
    elif aligned_on == "progress":
        out.append(f"A and B lasted differently ({a.duration_s:.3g} s and {b.duration_s:.3g} "
                   "s): aligned on path progress, so speeds differ")  # fmt: skip
    for tag, s in (("A", a), ("B", b)):
        if s.status != "completed":
            out.append(f"{tag} is {s.status or 'of unknown status'}: its numbers cover "
                       "only what it ran")  # fmt: skip
    return out
