"""What crosses the pipes between the web process and the robot process: typed messages.

Commands go down (web -> robot), events come up (robot -> web). Every message is a small
frozen dataclass that pickles; a command that expects an answer carries a request id
``req`` and is answered by one ``Reply`` with the same id. The emergency stop does not
travel here: it has a channel of its own (``estop.py``), so that nothing queued on these
pipes can delay it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vgc_core.backends.base import SampleBlock
from vgc_core.geometry import Geometry
from vgc_core.loop import TrialResult
from vgc_core.spec import TrialSpec

__all__ = [
    "StartTrial", "StopTrial", "Describe", "Quit", "Command",
    "Ready", "BlockEvent", "Finished", "Reply", "Event", "TrialStarted",
]  # fmt: skip


# -- commands: web process -> robot process --------------------------------------------
@dataclass(frozen=True)
class StartTrial:
    """Plan ``spec`` and run it; answered with ``TrialStarted`` or the planning error."""

    req: int
    trial_id: str
    spec: TrialSpec
    record: bool
    estop_seq: int
    """The web side's emergency-stop count when the trial became current: an emergency
    stop numbered above it that reached the robot process first aborts this trial too."""
    labels: dict[str, str] | None = None
    """Written into the recording (an experiment's id, condition and repeat)."""


@dataclass(frozen=True)
class StopTrial:
    """End trial ``trial_id`` at its next block (before it moves, if it is planning)."""

    trial_id: str


@dataclass(frozen=True)
class Describe:
    """Answered with the backend's description, the arm's configuration and the process."""

    req: int


@dataclass(frozen=True)
class Quit:
    """Abort a running trial with ``reason`` (its recording is finished) and exit."""

    reason: str


Command = StartTrial | StopTrial | Describe | Quit


# -- events: robot process -> web process ----------------------------------------------
@dataclass(frozen=True)
class Ready:
    """The backend is built and warmed up; trials may start."""

    geometry: Geometry
    backend: str
    priority: str
    """The scheduling obtained: 'SCHED_FIFO 10', 'nice -10' or 'normal'."""


@dataclass(frozen=True)
class BlockEvent:
    """One block of samples of the running trial (for the viewers; may be dropped)."""

    trial_id: str
    block: SampleBlock


@dataclass(frozen=True)
class Finished:
    """A trial ended (its recording, if any, is closed)."""

    trial_id: str
    result: TrialResult


@dataclass(frozen=True)
class Reply:
    """The answer to command ``req``: a value (``ok``) or the exception to raise."""

    req: int
    ok: bool
    payload: Any


Event = Ready | BlockEvent | Finished | Reply


@dataclass(frozen=True)
class TrialStarted:
    """The robot process's answer to a trial that passed planning and started."""

    recording: str | None
    rate_hz: float
    steps: int
    desired_path: np.ndarray
    """A decimated copy of the desired tip path (m), for the scene."""
