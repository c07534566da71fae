"""The paper's gains (Table 2, Sec. 3.3 and 5.2) and default trial lengths per path.

The paper gives no VG gains for the step tests (Sec. 3.3 uses PID only) nor any
gains for user waypoints; those rows reuse the straight line's gains (the step's ki
is Sec. 3.3.2's 25). The paper gives no trial durations either; ours are chosen so
that the tip moves at a few cm/s, like the figures suggest.
"""

from __future__ import annotations

from typing import Literal, overload

from .controllers import PIDGains, VGGains
from .errors import InvalidParameter

__all__ = ["PAPER_GAINS", "DEFAULT_DURATION_S", "paper_gains"]

PAPER_GAINS: dict[str, tuple[PIDGains, VGGains]] = {
    # Sec. 3.3.2: kp = 200, ki = 25, kd = 4 (PID only)
    "step": (PIDGains(kp=200.0, ki=25.0, kd=4.0), VGGains(k1=13000.0, ki=25.0, k2=0.035)),
    # Table 2, Sec. 4.2.1
    "line": (PIDGains(kp=200.0, ki=23.0, kd=2.4), VGGains(k1=13000.0, ki=23.0, k2=0.035)),
    # Table 2, Sec. 4.2.2
    "circle": (PIDGains(kp=180.0, ki=19.0, kd=2.3), VGGains(k1=10500.0, ki=19.0, k2=0.040)),
    # Sec. 5.2 (the real robot)
    "spiral": (PIDGains(kp=160.0, ki=20.0, kd=1.0), VGGains(k1=20300.0, ki=20.0, k2=0.008)),
    "waypoints": (PIDGains(kp=200.0, ki=23.0, kd=2.4), VGGains(k1=13000.0, ki=23.0, k2=0.035)),
}

DEFAULT_DURATION_S: dict[str, float] = {
    "step": 1.0,
    "line": 10.0,
    "circle": 10.0,
    "spiral": 30.0,
    "waypoints": 10.0,
}


@overload
def paper_gains(path_kind: str, controller: Literal["pid"]) -> PIDGains: ...
@overload
def paper_gains(path_kind: str, controller: Literal["vg"]) -> VGGains: ...
@overload
def paper_gains(path_kind: str, controller: str) -> PIDGains | VGGains: ...
def paper_gains(path_kind: str, controller: str) -> PIDGains | VGGains:
    """The paper's gains for a path kind and controller ('pid' or 'vg')."""
    if path_kind not in PAPER_GAINS:
        raise InvalidParameter("path", path_kind, "one of " + ", ".join(PAPER_GAINS))
    if controller not in ("pid", "vg"):
        raise InvalidParameter("controller", controller, "pid or vg")
    pid, vg = PAPER_GAINS[path_kind]
    return pid if controller == "pid" else vg
