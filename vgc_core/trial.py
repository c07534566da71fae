"""One call that plans and runs a trial: what `vgc run` and the server both use."""

from __future__ import annotations

from collections.abc import Iterable

from .backends.base import Backend
from .controllers import Controller
from .errors import UnreachablePath
from .loop import ControlLoop, Subscriber, TrialResult
from .paths import Path
from .planning import Limits, plan_trial

__all__ = ["run_trial"]


def run_trial(
    backend: Backend,
    controller: Controller,
    path: Path,
    *,
    rate_hz: float = 1000.0,
    duration_s: float = 10.0,
    limits: Limits = Limits(),
    subscribers: Iterable[Subscriber] = (),
    realtime: bool = False,
) -> TrialResult:
    """Plan ``path`` and run it; an unreachable path gives a 'rejected' result.

    Other bad parameters raise InvalidParameter before anything moves.
    """
    try:
        plan = plan_trial(backend.geometry, path, rate_hz, duration_s, limits)
    except UnreachablePath as refusal:
        return TrialResult.rejected(str(refusal), controller, path.to_dict(), backend.name, rate_hz)
    loop = ControlLoop(backend, controller, plan, realtime=realtime)
    for subscriber in subscribers:
        loop.subscribe(subscriber)
    return loop.run()
