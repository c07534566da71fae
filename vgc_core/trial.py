"""Setting up and running one trial: the one place that wires plan, loop and recorder.

``wire_trial`` takes a plan and a controller and returns a ``TrialRun``: the control
loop with its subscribers and, when asked, the recorder subscribed to it. ``run()``
runs it and finishes the recording, with one rule for how a recorder failure shows in
the result. ``run_trial`` (a controller and a path) and ``run_spec`` (a ``TrialSpec``,
whose VG gains may be matched on the plan) plan and wire through it; the server's robot
process plans, wires and runs the same way, so `vgc run` and `vgc serve` cannot
disagree about a trial.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

from .backends.base import Backend
from .controllers import Controller
from .errors import InvalidParameter, UnreachablePath
from .loop import ControlLoop, Subscriber, TrialResult
from .paths import Path as DesiredPath
from .planning import Limits, TrialPlan, plan_trial
from .spec import TrialSpec

__all__ = ["TrialRun", "wire_trial", "run_trial", "run_spec", "prepare_spec", "plan_spec",
           "use_spec_noise", "controller_without_plan"]  # fmt: skip


class TrialRun:
    """A planned trial, wired and ready: ``run()`` it once (from any one thread)."""

    def __init__(self, backend: Backend, plan: TrialPlan, controller: Controller,
                 loop: ControlLoop, recorder=None) -> None:  # fmt: skip
        self.backend = backend
        self.plan = plan
        self.controller = controller
        self.loop = loop
        self.recorder = recorder
        """The TrialRecorder, or None when not recording."""

    @property
    def recording(self) -> Path | None:
        """The recording's file, if this trial is recorded."""
        return self.recorder.path if self.recorder is not None else None

    def run(self) -> TrialResult:
        """Run the loop, then finish the recording. A recorder that failed during the
        trial stopped it (``_recorder_failed``); one that fails at the end turns a
        completed trial into an aborted one: the file does not hold all of it."""
        result = self.loop.run()
        recorder = self.recorder
        if recorder is None:
            return result
        recorder.finish(result)
        if recorder.error is not None and result.status == "completed":
            result = dataclasses.replace(result, status="aborted", reason=recorder.error)
        path = recorder.path
        return dataclasses.replace(result, recording=str(path) if path else None)

    def _recorder_failed(self, reason: str) -> None:
        self.loop.abort(reason)


def wire_trial(
    backend: Backend,
    plan: TrialPlan,
    controller: Controller,
    *,
    realtime: bool = False,
    recordings: Path | str | None = None,
    subscribers: Iterable[Subscriber] = (),
    labels: Mapping[str, str] | None = None,
) -> TrialRun:
    """The loop for ``plan``, recorded into ``recordings`` (a folder; None: no
    recording) with ``labels`` in its metadata. Raises RecordingWriteError before
    anything moves if the recording cannot be started, and InvalidParameter if the
    backend cannot feed the controller (its ``check_controller``, when it has one: the
    serial backend without a tip tracker refuses task-space error)."""
    check_controller = getattr(backend, "check_controller", None)
    if check_controller is not None:
        check_controller(controller)
    loop = ControlLoop(backend, controller, plan, realtime=realtime)
    trial = TrialRun(backend, plan, controller, loop)
    if recordings is not None:
        from .recording import TrialRecorder  # mcap is only needed when recording

        recorder = TrialRecorder(recordings, plan, controller, backend, realtime=realtime,
                                 labels=labels)  # fmt: skip
        recorder.open()
        recorder.on_fault = trial._recorder_failed
        loop.subscribe(recorder)
        trial.recorder = recorder
    for subscriber in subscribers:
        loop.subscribe(subscriber)
    return trial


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
    trial = wire_trial(backend, plan, controller, realtime=realtime, recordings=recordings,
                       subscribers=subscribers)  # fmt: skip
    return trial.run()


def use_spec_noise(backend: Backend, spec: TrialSpec) -> None:
    """Give the simulator the spec's noise (or its plant's own, when the spec has none);
    a spec with noise on any other backend is refused before anything moves."""
    use_noise = getattr(backend, "use_noise", None)
    if use_noise is None:
        if spec.noise is not None:
            raise InvalidParameter(
                "noise", spec.noise.to_dict(),
                f"only on the simulation backend (this one is {backend.name})",
            )  # fmt: skip
        return
    use_noise(spec.noise)


def plan_spec(backend: Backend, spec: TrialSpec, limits: Limits = Limits()) -> TrialPlan:
    """The plan of ``spec`` on ``backend``'s geometry (UnreachablePath if it cannot be)."""
    return plan_trial(backend.geometry, spec.build_path(), spec.rate_hz, spec.duration, limits)


def prepare_spec(
    backend: Backend,
    spec: TrialSpec,
    *,
    limits: Limits = Limits(),
    subscribers: Iterable[Subscriber] = (),
    realtime: bool = False,
    recordings: Path | str | None = None,
    labels: Mapping[str, str] | None = None,
    before_wiring: Callable[[], None] | None = None,
) -> TrialRun:
    """Everything between a ``TrialSpec`` and a trial ready to run, in one place: the
    simulator's noise, the plan, the controller (matched gains need the plan) and the
    wiring. Raises UnreachablePath (nothing moves), InvalidParameter or
    RecordingWriteError. ``before_wiring`` runs after planning, before the recorder's
    thread starts (the robot process lowers its scheduling there)."""
    use_spec_noise(backend, spec)
    plan = plan_spec(backend, spec, limits)
    controller = spec.build_controller(backend.geometry, plan)
    if before_wiring is not None:
        before_wiring()
    return wire_trial(backend, plan, controller, realtime=realtime, recordings=recordings,
                      subscribers=subscribers, labels=labels)  # fmt: skip


def run_spec(
    backend: Backend,
    spec: TrialSpec,
    *,
    limits: Limits = Limits(),
    subscribers: Iterable[Subscriber] = (),
    realtime: bool = False,
    recordings: Path | str | None = None,
    labels: Mapping[str, str] | None = None,
) -> TrialResult:
    """``run_trial`` for a ``TrialSpec``: the controller is built on the plan, so VG
    gains matched to a PID use the plan's mean |Lambda| (``TrialSpec``). ``labels``
    go into the recording (an experiment's id and condition)."""
    path = spec.build_path()
    try:
        trial = prepare_spec(backend, spec, limits=limits, subscribers=subscribers,
                             realtime=realtime, recordings=recordings, labels=labels)  # fmt: skip
    except UnreachablePath as refusal:
        return TrialResult.rejected(str(refusal), controller_without_plan(spec), path.to_dict(),
                                    backend.name, spec.rate_hz)  # fmt: skip
    return trial.run()


def controller_without_plan(spec: TrialSpec) -> Controller:
    """The controller to name in a result that has no plan (a rejection, a robot process
    that died with it): matched gains have nothing to match on, so the paper's stand in."""
    if spec.gain_rule == "matched":
        return dataclasses.replace(spec, vg_gains="paper", kp=None, kd=None).build_controller()
    return spec.build_controller()
