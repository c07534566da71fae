"""The backend interface and the block of samples it fills.

The control loop executes a trial as consecutive blocks of control steps. For each
block it hands the backend the controller, the servo's state and the plan, and the
backend performs the steps: measure, run the servo law (the one compiled
``controllers._control_law``), command the motors. An in-process simulator does a
whole block in one compiled call; a hardware backend does one step per block and
waits for the robot. The loop owns time: it paces blocks, checks for stop requests
between them, and hands every block to its subscribers.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from ..controllers import Controller, ServoState
from ..geometry import Geometry
from ..planning import TrialPlan

__all__ = ["Backend", "SampleBlock", "Sample"]


@dataclass(frozen=True)
class Sample:
    """One control step, as subscribers and recordings see it (SI units)."""

    t: float
    x_desired: np.ndarray
    x_actual: np.ndarray
    rods_desired: np.ndarray
    rods_actual: np.ndarray
    voltage: np.ndarray
    config: np.ndarray
    lambda_vec: np.ndarray
    lambda_norm: float
    kp: float
    ki: float
    kd: float
    S: float
    """Fluctuation index at this step (NaN until defined)."""
    S_osc: float
    """Oscillation index at this step: S with each window's straight-line trend removed
    (NaN until defined)."""


@dataclass
class SampleBlock:
    """Consecutive control steps as arrays (row i = step ``first + i``)."""

    first: int
    t: np.ndarray
    x_desired: np.ndarray
    x_actual: np.ndarray
    rods_desired: np.ndarray
    rods_actual: np.ndarray
    voltage: np.ndarray
    config: np.ndarray
    lambda_vec: np.ndarray
    lambda_norm: np.ndarray
    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    S: np.ndarray
    S_osc: np.ndarray

    @classmethod
    def empty(cls, first: int, n: int) -> SampleBlock:
        z = np.zeros
        return cls(
            first=first, t=z(n), x_desired=z((n, 3)), x_actual=z((n, 3)),
            rods_desired=z((n, 6)), rods_actual=z((n, 6)), voltage=z((n, 6)),
            config=z((n, 4)), lambda_vec=z((n, 3)), lambda_norm=z(n), kp=z(n), ki=z(n),
            kd=z(n), S=np.full(n, np.nan), S_osc=np.full(n, np.nan),
        )  # fmt: skip

    def __len__(self) -> int:
        return int(self.t.size)

    def truncated(self, n: int) -> SampleBlock:
        """The first n steps of this block."""
        kw = {f.name: getattr(self, f.name)[:n] for f in fields(self) if f.name != "first"}
        return SampleBlock(first=self.first, **kw)

    def sample(self, i: int) -> Sample:
        """Row i as a Sample."""
        kw = {f.name: getattr(self, f.name)[i] for f in fields(self) if f.name != "first"}
        for k in ("t", "lambda_norm", "kp", "ki", "kd", "S", "S_osc"):
            kw[k] = float(kw[k])
        return Sample(**kw)

    def __iter__(self):
        return (self.sample(i) for i in range(len(self)))

    @property
    def tracking_error(self) -> np.ndarray:
        """x_actual - x_desired, m (n, 3)."""
        return self.x_actual - self.x_desired


class Backend(Protocol):
    """What the control loop needs from a robot, simulated or real."""

    name: str
    """'sim' or 'serial': written into results and recordings."""
    geometry: Geometry
    """The robot's kinematic parameters (the planner needs them)."""

    def prepare(self, plan: TrialPlan) -> np.ndarray:
        """Bring the robot to rest at the plan's start; return the voltages that hold
        it there (the servo's integral starts from them)."""

    def run_block(
        self, controller: Controller, servo: ServoState, plan: TrialPlan, out: SampleBlock
    ) -> None:
        """Perform the control steps out.first .. out.first + len(out) - 1 and fill
        ``out`` (all but S and S_osc). Raises BackendFault after zeroing the outputs."""

    def zero_outputs(self) -> None:
        """Command zero voltage to every motor at once."""

    def describe(self) -> dict[str, object]:
        """What this backend is (plant, parameters), for results and recordings."""
