"""A backend for testing how the control loop stops: it logs every call, in order, with
its time and the voltages it was asked to command, and it can hold one block mid-way
(waiting on an Event) so that a stop or an abort from another thread lands inside
that block, where a real robot is mid-motion."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vgc_core import Controller, Geometry
from vgc_core.backends.base import SampleBlock
from vgc_core.controllers import ServoState
from vgc_core.planning import TrialPlan

ZERO = (0.0,) * 6


@dataclass(frozen=True)
class Call:
    """One call into the backend."""

    what: str
    """prepare, run_block (entered: the block's first command goes out), block_returned
    or zero_outputs."""
    block: int | None
    """Which run_block call (0, 1, ...) for run_block and block_returned."""
    t: float
    """time.perf_counter() when it happened."""
    volts: tuple[float, ...]
    """The voltages commanded by this call (zeros for all but run_block)."""


class HeldBackend:
    """Commands ``volts`` on every motor in every block; block ``hold_block`` commands,
    then waits until ``release`` is set. Like an honest hardware backend, a block that
    finds the outputs zeroed when it resumes commands nothing more."""

    name = "held"

    def __init__(self, hold_block: int | None = None, volts: float = 1.5,
                 timeout_s: float = 10.0) -> None:  # fmt: skip
        self.geometry = Geometry()
        self.hold_block = hold_block
        self.volts = (float(volts),) * 6
        self.timeout_s = timeout_s
        self.calls: list[Call] = []
        self.held = threading.Event()
        """Set while the held block waits (its first command has gone out)."""
        self.release = threading.Event()
        """Set it to let the held block return."""
        self.on_zero: Callable[[], None] | None = None
        """Run inside the next zero_outputs call, once: what the calling thread does
        right after zeroing (e.g. get preempted) before it returns."""
        self._lock = threading.Lock()
        self._blocks = 0
        self._zeroed = False

    def _log(self, what: str, block: int | None = None, volts: tuple[float, ...] = ZERO) -> None:
        with self._lock:
            self.calls.append(Call(what, block, time.perf_counter(), volts))

    # -- Backend interface -----------------------------------------------------------
    def prepare(self, plan: TrialPlan) -> np.ndarray:
        self._zeroed = False
        self._log("prepare")
        return np.zeros(6)

    def run_block(self, controller: Controller, servo: ServoState, plan: TrialPlan,
                  out: SampleBlock) -> None:  # fmt: skip
        block = self._blocks
        self._blocks += 1
        self._log("run_block", block, self.volts)
        if block == self.hold_block:
            self.held.set()
            if not self.release.wait(self.timeout_s):
                raise AssertionError(f"block {block} was held and never released")
        k0, n = out.first, len(out)
        out.t[:] = plan.t[k0 : k0 + n]
        out.x_desired[:] = out.x_actual[:] = plan.x_desired[k0 : k0 + n]
        out.rods_desired[:] = out.rods_actual[:] = plan.rods_desired[k0 : k0 + n]
        out.voltage[:] = 0.0 if self._zeroed else self.volts
        self._log("block_returned", block)

    def zero_outputs(self) -> None:
        self._zeroed = True
        self._log("zero_outputs")
        hook, self.on_zero = self.on_zero, None
        if hook is not None:
            hook()

    def describe(self) -> dict[str, object]:
        return {"backend": self.name}

    # -- for the tests -----------------------------------------------------------------
    def index(self, what: str, block: int | None = None) -> int:
        """Position of the first such call in ``calls`` (ValueError if none)."""
        with self._lock:
            for i, call in enumerate(self.calls):
                if call.what == what and (block is None or call.block == block):
                    return i
        raise ValueError(f"no {what} call (block {block}) in {self.whats()}")

    def whats(self) -> list[str]:
        """The calls in order, as short words (for failure messages)."""
        with self._lock:
            return [c.what if c.block is None else f"{c.what}[{c.block}]" for c in self.calls]

    def commands_after_first_zero(self) -> list[Call]:
        """Every non-zero command that went out after the outputs were first zeroed."""
        first = self.index("zero_outputs")
        with self._lock:
            later = self.calls[first + 1 :]
        return [c for c in later if any(v != 0.0 for v in c.volts)]
