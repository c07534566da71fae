"""One call that plans, records and runs a trial: what `vgc run` and the server use."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

from .backends.base import Backend
from .controllers import Controller
from .errors import UnreachablePath
from .loop import ControlLoop, Subscriber, TrialResult
from .paths import Path as DesiredPath
from .planning import Limits, plan_trial

__all__ = ["run_trial"]


def run_trial(
    backend: Backend,
    controller: Controller,
    path: DesiredPath,
    *,
    rate_hz: float = 1000.0,
    duration_s: float = 10.0,
    limits: Limits = Limits(),
    subscribers: Iterable[Subscriber] = (),
    realtime: bool = False,
    recordings: Path | str | None = None,
) -> TrialResult:
    """Plan ``path``, record into ``recordings`` (a folder; None: no recording) and run.

    An unreachable path gives a 'rejected' result and no recording. A recording that
    cannot be started raises RecordingWriteError before anything moves; one that fails
    during the trial aborts it, with the reason in the result. Other bad parameters
    raise InvalidParameter before anything moves.
    """
    try:
        plan = plan_trial(backend.geometry, path, rate_hz, duration_s, limits)
    except UnreachablePath as refusal:
        return TrialResult.rejected(str(refusal), controller, path.to_dict(), backend.name, rate_hz)
    loop = ControlLoop(backend, controller, plan, realtime=realtime)
    recorder = None
    if recordings is not None:
        from .recording import TrialRecorder  # mcap is only needed when recording

        recorder = TrialRecorder(recordings, plan, controller, backend, realtime=realtime)
        recorder.open()
        recorder.on_fault = loop.abort
        loop.subscribe(recorder)
    for subscriber in subscribers:
        loop.subscribe(subscriber)
    result = loop.run()
    if recorder is not None:
        recorder.finish(result)
        result = dataclasses.replace(
            result, recording=str(recorder.path) if recorder.path else None
        )
    return result
