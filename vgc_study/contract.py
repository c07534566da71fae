"""What an experiment returns, and the small formatting helpers every experiment uses
so that a number is written the same way in the claims table and in the sections."""

from __future__ import annotations

import math
from typing import NotRequired, TypedDict

__all__ = [
    "VERDICTS",
    "Claim",
    "Section",
    "Verdict",
    "verdict",
    "share_verdict",
    "claim",
    "md_table",
    "num",
    "pct",
    "percent_higher",
    "red",
    "points_apart",
    "reduction_percent",
    "sci",
]


class Claim(TypedDict):
    """One row of the report's claims table: the paper's value beside ours."""

    claim: str
    paper: str
    ours: str
    difference: str
    note: str


VERDICTS = ("reproduced", "partly", "not reproduced", "not testable on this model")
"""The verdicts the report's opening table may give a claim."""


class Verdict(TypedDict):
    """One row of the report's opening table: a claim of the paper and what we found."""

    claim: str
    paper: str
    ours: str
    verdict: str
    """One of ``VERDICTS``, decided by the experiment from its measured numbers."""
    reason: str
    """One line: why this verdict."""


def verdict(claim: str, paper: str, ours: str, verdict: str, reason: str) -> Verdict:
    if verdict not in VERDICTS:
        raise ValueError(f"verdict {verdict!r} is not one of {VERDICTS}")
    return Verdict(claim=claim, paper=paper, ours=ours, verdict=verdict, reason=reason)


def share_verdict(hits: int, total: int) -> str:
    """'reproduced' when every case shows the effect, 'partly' when some do, else 'not
    reproduced' (and 'not testable on this model' with no case at all)."""
    if total == 0:
        return "not testable on this model"
    if hits == total:
        return "reproduced"
    return "partly" if hits else "not reproduced"


class Section(TypedDict):
    """What ``run()`` of an experiment module returns."""

    title: str
    markdown: str
    claims: list[Claim]
    figures: list[str]
    """PNG paths relative to the figures folder."""
    conclusions: NotRequired[list[str]]
    """Plain-language sentences filled with measured numbers (optional)."""
    verdicts: NotRequired[list[Verdict]]
    """The experiment's rows of the report's opening verdict table (optional)."""
    findings: NotRequired[list[str]]
    """Sentences for the report's opening paragraph of what the study found, filled
    with measured numbers (optional)."""
    data: NotRequired[dict[str, object]]
    """The measured numbers behind the markdown (optional; for tests and reuse)."""


def claim(claim: str, paper: str, ours: str, difference: str, note: str = "") -> Claim:
    return Claim(claim=claim, paper=paper, ours=ours, difference=difference, note=note)


def num(value: float | None, digits: int = 4) -> str:
    """A number with ``digits`` significant digits; 'n/a' for None or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}g}"


def sci(value: float | None) -> str:
    """A small quantity such as S (m^2) in scientific notation."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.3e}"


def pct(value: float | None) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.1f}%"


def red(value: float | None) -> str:
    """A reduction as the report shows it: '62.1 %', '−43.0 %', and beyond -100 % a
    ratio ('3,550× higher'): the one formatting of ``vgc_core.reduction``, shared with
    `vgc compare` and the dashboard."""
    from vgc_core.reduction import reduction_text

    return reduction_text(value)


def points_apart(ours: float | None, paper: float) -> str:
    """Our reduction against the paper's, in percentage points; a ratio-sized
    difference (ours beyond -100 %) is not written as thousands of points."""
    if ours is None or not math.isfinite(ours):
        return "n/a"
    if ours < -100.0:
        return "opposite sign (VG higher)"
    return f"{ours - paper:+.1f} percentage points"


def reduction_percent(reference: float, other: float) -> float:
    """How much lower ``other`` is than ``reference``, in % of the reference (the
    paper's 'decreases S by X%'); negative when ``other`` is higher."""
    return 100.0 * (reference - other) / reference


def percent_higher(low: float, high: float) -> float:
    """How much higher ``high`` is than ``low``, in % of ``low`` (the paper's
    '|A2| is 334.3% higher than |A1|')."""
    return 100.0 * (high - low) / low


def md_table(headers: list[str], rows: list[list[str]]) -> str:
    """A Markdown table; '|' inside a cell is escaped."""

    def cell(text: object) -> str:
        return str(text).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in headers) + " |"]
    lines.append("|" + "|".join("---" for _ in headers) + "|")
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"
