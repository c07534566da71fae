"""Readable reductions (vgc_core.reduction) and a comparison's caveats (caveats)."""

from __future__ import annotations

import math

import pytest

from vgc_core.loop import Range
from vgc_core.recording.caveats import gain_ratio, warnings_for
from vgc_core.recording.compare import TrialStats
from vgc_core.reduction import format_ratio, headline, reduction_percent, reduction_text


def test_reduction_percent_is_the_papers_convention_and_none_when_undefined():
    assert reduction_percent(2.0, 0.5) == pytest.approx(75.0)
    assert reduction_percent(1.0, 3.0) == pytest.approx(-200.0)
    for a, b in ((0.0, 1.0), (None, 1.0), (1.0, None), (math.inf, 1.0), (math.nan, 1.0)):
        assert reduction_percent(a, b) is None


@pytest.mark.parametrize(("ratio", "text"), [
    (1.0, "1\u00d7"), (2.434, "2.43\u00d7"), (35.54, "35.5\u00d7"), (354.9, "355\u00d7"),
    (3549.3, "3,550\u00d7"), (155159.6, "155,000\u00d7"), (math.inf, "n/a"),
])  # fmt: skip
def test_ratios_have_three_significant_figures_and_separators(ratio, text):
    assert format_ratio(ratio) == text


def test_a_reduction_beyond_minus_100_percent_becomes_a_ratio():
    assert reduction_text(62.14) == "62.1 %"
    assert reduction_text(-43.04) == "\u221243.0 %"
    assert reduction_text(-100.0) == "\u2212100.0 %"  # twice as high: still a percentage
    # The unreadable examples: -354930 % and -15515862.7 %.
    assert reduction_text(-354930.0) == "3,550\u00d7 higher"
    assert reduction_text(-15515862.7) == "155,000\u00d7 higher"
    assert reduction_text(None) == "n/a"


def test_headlines_say_what_the_figure_is():
    good = headline(84.63, "mean S", "PID", "VG")
    assert (good.figure, good.better) == ("84.6 %", True)
    assert good.sentence == "VG's mean S is 84.6 % lower than PID's."
    worse = headline(-43.0, "mean S_osc", "A", "B")
    assert (worse.figure, worse.better) == ("+43.0 %", False)
    assert "43.0 % higher" in worse.sentence
    huge = headline(-354930.0, "mean S", "A", "B")
    assert huge.figure == "3,550\u00d7" and huge.sentence == "B's mean S is 3,550\u00d7 A's."
    assert headline(None, "mean S", "A", "B").better is None
    assert headline(0.01, "mean S", "A", "B").better is None  # equal to the precision shown


def _stats(kind: str, kp: float, kd: float, s: float, s_osc: float, path: str = "circle",
           status: str = "completed", duration: float = 3.0) -> TrialStats:  # fmt: skip
    return TrialStats(name=f"{kind}.mcap", controller=kind, path_kind=path, status=status,
                      duration_s=duration, steps=3000, mean_S=s, mean_S_osc=s_osc,
                      rms_error_m=1e-3, max_error_m=2e-3, lambda_norm=Range(4, 24, 20),
                      kp=Range(kp, kp, kp), kd=Range(kd, kd, kd))  # fmt: skip


def test_stiffer_gains_and_lag_dominated_s_are_named():
    a = _stats("pid", 180.0, 2.0, 2.2e-8, 2e-11)
    b = _stats("vg", 500.0, 1.0, 3.5e-9, 3e-12)
    assert gain_ratio(a, b) == {"kp": pytest.approx(500 / 180), "kd": pytest.approx(0.5)}
    warnings = warnings_for(a, b, "time")
    assert warnings[0].startswith("B's mean kp is 2.78\u00d7 A's; B's mean kd is 0.5\u00d7 A's")
    assert "mostly stiffness" in warnings[0]
    assert any("lag slope" in w and "compare S_osc" in w for w in warnings)


def test_a_like_for_like_comparison_has_no_caveats():
    a = _stats("pid", 180.0, 2.0, 2e-8, 1e-8)
    b = _stats("vg", 190.0, 2.1, 1e-8, 5e-9)
    assert warnings_for(a, b, "time") == []


def test_disagreement_other_paths_and_unfinished_trials_are_named():
    a = _stats("pid", 180.0, 2.0, 2e-8, 1e-8)
    b = _stats("vg", 180.0, 2.0, 1e-8, 2e-8, path="line", status="stopped", duration=2.0)
    text = " | ".join(warnings_for(a, b, "progress"))
    assert "lower mean S but the higher mean S_osc" in text
    assert "A ran a circle path and B a line" in text
    assert "B is stopped" in text
    same_path = _stats("vg", 180.0, 2.0, 1e-8, 5e-9, duration=2.0)
    assert "aligned on path progress" in " ".join(warnings_for(a, same_path, "progress"))
