"""The control loop: one implementation that runs every trial, simulated or real.

``ControlLoop`` takes a backend, a controller and a trial plan. It runs the plan as
blocks of control steps (``block_s`` of trial time each; a hardware backend may ask
for single steps), computes the fluctuation and oscillation indices as it goes, hands
every block to its subscribers, and ends with a ``TrialResult``. It owns time: with
``realtime=True`` it paces blocks to the wall clock (the server's live view);
otherwise it runs as fast as the backend allows.

Stopping: ``stop()`` ends the trial at the next block boundary with status
"stopped"; ``abort(reason)`` zeroes the outputs at once and ends it "aborted". Both
are safe to call from another thread, also before ``run()`` starts (the server's stop
during planning): then ``run()`` returns at once without preparing the backend, which
on hardware would move the arm to the start. A backend fault zeroes the outputs and
ends the trial "aborted" with the fault's message; whatever was recorded up to it
stays.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from .backends.base import Backend, SampleBlock
from .controllers import Controller, ServoState
from .errors import BackendFault, InvalidParameter
from .fluctuation import SAMPLE_PERIOD_S, WINDOW, FluctuationMeter, sample_stride
from .planning import TrialPlan

__all__ = ["ControlLoop", "TrialResult", "Range", "Subscriber", "STATUSES"]

Subscriber = Callable[[SampleBlock], None]
"""Called with every block of samples, on the loop's thread. Keep it short."""

STATUSES = ("completed", "stopped", "aborted", "rejected")


@dataclass(frozen=True)
class Range:
    """Smallest and largest value of a signal over a trial (with its mean where useful)."""

    min: float
    max: float
    mean: float | None = None

    def to_dict(self) -> dict[str, float]:
        d = {"min": self.min, "max": self.max}
        if self.mean is not None:
            d["mean"] = self.mean
        return d


@dataclass(frozen=True)
class TrialResult:
    """How a trial went; ``vgc run --json`` prints exactly ``to_dict()``."""

    status: str
    """completed, stopped, aborted or rejected."""
    reason: str
    steps: int
    duration_s: float
    mean_S: float | None
    """Mean fluctuation index, m^2 (None if no window was filled)."""
    mean_S_osc: float | None
    """Mean oscillation index S_osc (S with each window's line removed), m^2 (None if
    no window was filled)."""
    rms_error_m: float | None
    max_error_m: float | None
    lambda_norm: Range | None
    kp: Range | None
    kd: Range | None
    controller: dict[str, object] = field(default_factory=dict)
    path: dict[str, object] = field(default_factory=dict)
    backend: str = ""
    rate_hz: float = 0.0
    recording: str | None = None
    pacing_ms: dict[str, float] | None = None
    """Realtime trials: how late blocks started against the wall-clock schedule
    (p50, p99, max, in ms); None for trials run as fast as possible."""

    def to_dict(self) -> dict[str, object]:
        d = asdict(self)
        for key in ("lambda_norm", "kp", "kd"):
            value = getattr(self, key)
            d[key] = value.to_dict() if value is not None else None
        return d

    @classmethod
    def rejected(cls, reason: str, controller: Controller, path: dict[str, object],
                 backend: str = "", rate_hz: float = 0.0) -> TrialResult:  # fmt: skip
        """The result of a trial refused before anything moved."""
        return cls(
            status="rejected", reason=reason, steps=0, duration_s=0.0, mean_S=None,
            mean_S_osc=None, rms_error_m=None, max_error_m=None, lambda_norm=None, kp=None,
            kd=None, controller=controller.to_dict(), path=path, backend=backend, rate_hz=rate_hz,
        )  # fmt: skip


class _Stats:
    """Running summaries of one trial (cheap per block)."""

    def __init__(self) -> None:
        self.steps = 0
        self.err2 = 0.0
        self.err_max = 0.0
        self.lam = [math.inf, -math.inf, 0.0]
        self.kp = [math.inf, -math.inf, 0.0]
        self.kd = [math.inf, -math.inf, 0.0]

    def add(self, block: SampleBlock, e: np.ndarray) -> None:
        """Add a block and the norms of its tracking errors (n)."""
        if len(block) == 0:
            return
        self.steps += len(block)
        self.err2 += float(e @ e)
        self.err_max = max(self.err_max, float(e.max()))
        self.lam[0] = min(self.lam[0], float(block.lambda_norm.min()))
        self.lam[1] = max(self.lam[1], float(block.lambda_norm.max()))
        self.lam[2] += float(block.lambda_norm.sum())
        for acc, values in ((self.kp, block.kp), (self.kd, block.kd)):
            acc[0] = min(acc[0], float(values.min()))
            acc[1] = max(acc[1], float(values.max()))
            acc[2] += float(values.sum())


class ControlLoop:
    """Runs one trial: blocks of control steps, subscribers, stop and abort."""

    def __init__(
        self,
        backend: Backend,
        controller: Controller,
        plan: TrialPlan,
        *,
        sample_period_s: float = SAMPLE_PERIOD_S,
        block_s: float | None = None,
        realtime: bool = False,
        max_error_m: float = 0.2,
    ) -> None:
        if block_s is None:
            block_s = 0.01 if realtime else 1.0
        if not math.isfinite(block_s) or block_s <= 0:
            raise InvalidParameter("block_s", block_s, "a block length > 0 s")
        if not math.isfinite(max_error_m) or max_error_m <= 0:
            raise InvalidParameter("max_error_m", max_error_m, "a distance > 0 m")
        self.max_error_m = max_error_m
        self.backend = backend
        self.controller = controller
        self.plan = plan
        self.realtime = realtime
        self.block_steps = max(1, int(round(block_s * plan.rate_hz)))
        self.meter = FluctuationMeter(sample_stride(plan.dt, sample_period_s), WINDOW)
        self._subscribers: list[Subscriber] = []
        self._stop = threading.Event()
        self._abort_reason: str | None = None
        self._lock = threading.Lock()
        self.steps_done = 0
        self._first_bad = 0

    def subscribe(self, subscriber: Subscriber) -> None:
        """Receive every block of samples (on the loop's thread)."""
        self._subscribers.append(subscriber)

    def stop(self) -> None:
        """End the trial at the next block boundary (status 'stopped')."""
        self._stop.set()

    def abort(self, reason: str) -> None:
        """Zero the outputs now and end the trial (status 'aborted').

        The stop flag is raised before the outputs are zeroed: were it raised after, a
        block ending while this thread is between the two would find no stop request
        and start the next block, commanding voltages again after the zeroing.
        """
        with self._lock:
            if self._abort_reason is None:
                self._abort_reason = reason
        self._stop.set()
        self.backend.zero_outputs()

    @property
    def progress(self) -> float:
        """Fraction of the plan's steps done (0..1)."""
        return self.steps_done / self.plan.steps

    def run(self) -> TrialResult:
        """Run the trial to its end, a stop, an abort or a backend fault."""
        plan = self.plan
        stats = _Stats()
        if self._stop.is_set():  # stopped or aborted before it began: nothing may move
            return self._result(*self._stopped_status(), stats)
        try:  # a hardware backend connects and moves to the start here
            preload = self.backend.prepare(plan)
        except BackendFault as err:
            self.backend.zero_outputs()
            why = self._abort_reason or f"before the first step: {err}"
            return self._result("aborted", why, stats)
        servo = ServoState(preload if self.controller.settings.preload_integral else None)
        status, reason = "completed", "the plan ran to its end"
        wall0 = time.perf_counter()
        lateness: list[float] = []
        k = 0
        while k < plan.steps:
            if self.realtime:
                lateness.append(time.perf_counter() - (wall0 + k * plan.dt))
            if self._stop.is_set():
                status, reason = self._stopped_status()
                break
            n = min(self.block_steps, plan.steps - k)
            block = SampleBlock.empty(k, n)
            try:
                self.backend.run_block(self.controller, servo, plan, block)
            except BackendFault as err:
                self.backend.zero_outputs()
                # An abort (emergency stop) that made the backend fail names the cause.
                status, reason = "aborted", self._abort_reason or str(err)
                break
            # The error and its norms once per block: the safety check, S and the
            # statistics all read them (computed three times, it was a tenth of a trial's time).
            error = block.tracking_error
            norms = np.sqrt(np.einsum("ij,ij->i", error, error))
            fault = self._safety_fault(block, norms)
            if fault is not None:
                self.backend.zero_outputs()
                status, reason = "aborted", fault
                block = block.truncated(self._first_bad)
                error, norms = error[: len(block)], norms[: len(block)]
            block.S[:], block.S_osc[:] = self.meter.update_both(error)
            stats.add(block, norms)
            k += len(block)
            self.steps_done = k
            for subscriber in self._subscribers:
                subscriber(block)
            if status == "aborted":
                break
            if self.realtime:
                lag = wall0 + k * plan.dt - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
        else:
            if self._stop.is_set() and self._abort_reason is not None:
                status, reason = self._stopped_status()
        # Motors off after every trial, however it ended (a robot must not keep pushing).
        self.backend.zero_outputs()
        result = self._result(status, reason, stats)
        if lateness:
            late = np.maximum(np.array(lateness), 0.0) * 1000.0
            pacing = {q: float(np.percentile(late, v)) for q, v in (("p50", 50), ("p99", 99))}
            result = dataclasses.replace(result, pacing_ms={**pacing, "max": float(late.max())})
        return result

    def _safety_fault(self, block: SampleBlock, err: np.ndarray) -> str | None:
        """A reason to abort if the arm left the safe envelope in this block (``err``:
        the norms of its tracking errors)."""
        bad = ~np.isfinite(err) | (err > self.max_error_m) | ~np.all(np.isfinite(block.voltage), 1)
        if not bad.any():
            return None
        i = int(np.argmax(bad))
        self._first_bad = i
        t = float(block.t[i])
        if not np.isfinite(err[i]):
            return f"the state became non-finite at t = {t:.3f} s (the closed loop is unstable)"
        if not np.all(np.isfinite(block.voltage[i])):
            return (f"the commanded voltage became non-finite at t = {t:.3f} s (a broken "
                    "control law or backend): outputs zeroed")  # fmt: skip
        return (
            f"tracking error {err[i] * 1000:.1f} mm exceeded the {self.max_error_m * 1000:.0f} mm "
            f"safety limit at t = {t:.3f} s (the closed loop is unstable or the arm is blocked)"
        )

    def _stopped_status(self) -> tuple[str, str]:
        with self._lock:
            if self._abort_reason is not None:
                return "aborted", self._abort_reason
        return "stopped", "stopped on request"

    def _result(self, status: str, reason: str, stats: _Stats) -> TrialResult:
        have = stats.steps > 0
        mean_s, mean_osc = self.meter.mean, self.meter.mean_osc
        return TrialResult(
            status=status,
            reason=reason,
            steps=stats.steps,
            duration_s=stats.steps * self.plan.dt,
            mean_S=None if math.isnan(mean_s) else mean_s,
            mean_S_osc=None if math.isnan(mean_osc) else mean_osc,
            rms_error_m=math.sqrt(stats.err2 / stats.steps) if have else None,
            max_error_m=stats.err_max if have else None,
            lambda_norm=Range(stats.lam[0], stats.lam[1], stats.lam[2] / stats.steps)
            if have
            else None,
            kp=Range(stats.kp[0], stats.kp[1], stats.kp[2] / stats.steps) if have else None,
            kd=Range(stats.kd[0], stats.kd[1], stats.kd[2] / stats.steps) if have else None,
            controller=self.controller.to_dict(),
            path=self.plan.path.to_dict(),
            backend=self.backend.name,
            rate_hz=self.plan.rate_hz,
        )
