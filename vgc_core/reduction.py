"""Reductions a reader can read: how B's number relates to A's, in figures and words.

The paper states its results as reductions, "VG decreases S by 62.1 %", that is
100 (S_A - S_B) / S_A. That convention is bounded above by 100 % but not below: a B
3,550 times worse is a "reduction" of -354,900 %, a number nobody reads correctly.
So a change of more than 100 % upwards is given as a ratio ("3,550x"), and every
place that shows a reduction (the CLI, the dashboard through the API, the report)
formats it with the functions here, so they cannot disagree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Headline", "format_ratio", "headline", "reduction_percent", "reduction_text"]


def reduction_percent(a: float | None, b: float | None) -> float | None:
    """100 (a - b) / a: how much lower ``b`` is than ``a`` in % of ``a`` (negative when
    it is higher); None when undefined (a missing or zero, b missing, not finite)."""
    if a is None or b is None or a == 0:
        return None
    value = 100.0 * (a - b) / a
    return value if math.isfinite(value) else None


def format_ratio(ratio: float) -> str:
    """A ratio to three significant figures with thousands separators: 2.43x, 35.5x,
    355x, 3,550x (the multiplication sign is U+00D7)."""
    if not math.isfinite(ratio):
        return "n/a"
    if ratio >= 1000:
        digits = int(math.floor(math.log10(ratio))) - 2
        return f"{round(ratio, -digits):,.0f}\u00d7"
    return f"{ratio:.3g}\u00d7"


def reduction_text(percent: float | None) -> str:
    """A reduction as a table cell: '62.1 %', '-43.0 %' (up to 100 % higher), and as a
    ratio beyond that: '3,550x higher'. 'n/a' when undefined."""
    if percent is None or not math.isfinite(percent):
        return "n/a"
    if percent < -100.0:
        return f"{format_ratio(1.0 - percent / 100.0)} higher"
    return f"{percent:.1f} %".replace("-", "\u2212")


@dataclass(frozen=True)
class Headline:
    """The one number of a comparison, and the sentence that says what it is."""

    figure: str
    """'62.1 %', '+43.0 %' or '3,550x' (empty when undefined)."""
    caption: str
    """What the figure is, e.g. 'lower mean S for B (VG) than for A (PID)'."""
    sentence: str
    """The whole statement, e.g. "B's (VG) mean S is 62.1 % lower than A's (PID)."."""
    better: bool | None
    """True when B's number is lower (better for S), None when undefined or equal."""

    def to_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


def headline(percent: float | None, quantity: str, a: str, b: str) -> Headline:
    """The headline of "B against A" for ``quantity`` (e.g. 'mean S'), labelled with
    the sides' names ``a`` and ``b`` (e.g. 'A (PID)')."""
    if percent is None or not math.isfinite(percent):
        return Headline("", f"{quantity}: undefined for one of the trials",
                        f"The {quantity} of {a} or {b} is undefined.", None)  # fmt: skip
    if percent >= 0.0:
        fig = f"{percent:.1f} %"
        if fig == "0.0 %":
            return Headline(fig, f"{quantity}: no difference at this precision",
                            f"{b}'s {quantity} equals {a}'s to 0.1 %.", None)  # fmt: skip
        return Headline(fig, f"lower {quantity} for {b} than for {a}",
                        f"{b}'s {quantity} is {fig} lower than {a}'s.", True)  # fmt: skip
    if percent >= -100.0:
        fig = f"+{-percent:.1f} %"
        return Headline(fig, f"higher {quantity} for {b} than for {a}",
                        f"{b}'s {quantity} is {-percent:.1f} % higher than {a}'s.", False)  # fmt: skip
    ratio = format_ratio(1.0 - percent / 100.0)
    return Headline(ratio, f"{b}'s {quantity} against {a}'s",
                    f"{b}'s {quantity} is {ratio} {a}'s.", False)  # fmt: skip
