"""The real robot over a serial port: a motor-controller board speaking
docs/serial-protocol.md, behind the same ``Backend`` interface as the simulator.

Each control step: take the board's latest telemetry (encoder counts -> rod lengths)
and the tip tracker's latest sample (``trackers.py``: the board's, one on the host, or
none: the tip is then the model's at the estimated configuration), estimate the
configuration, run the one compiled servo law
(``estimation._measured_step``), send the six voltages, and read the board's answer,
which is the next step's measurement. Steps are paced to the wall clock here, one at a
time; the control loop hands over blocks of them.

Every fault stops the trial at once: the outputs are commanded to zero, and
``BackendFault`` says what happened in words (the loop marks the trial aborted and the
recording keeps everything up to the fault). The port is closed on a fault and opened
again, with a fresh handshake, by the next trial: no server restart.

pyserial is imported only when a port is opened, so importing vgc_core never loads it.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar, cast

import numpy as np

from .. import serial_protocol as sp
from ..controllers import C_KI, C_UMAX, Controller, PIDGains, ServoSettings, ServoState
from ..errors import BackendFault, InvalidParameter
from ..estimation import MeasuredStepWork, _estimate_config, _measured_step
from ..geometry import Geometry
from ..kinematics import rod_lengths, rod_lengths_batch, tip_position, tip_position_batch
from ..planning import TrialPlan
from .base import SampleBlock
from .trackers import BoardTracker, TipTracker, make_tracker

__all__ = ["SerialRobot", "SerialLimits"]

_M = TypeVar("_M", bound=sp.Message)


class _Port(Protocol):
    """What is used of a pyserial port (``serial.serial_for_url``)."""

    def read(self, size: int = 1) -> bytes: ...
    def write(self, data: bytes) -> int | None: ...
    def close(self) -> None: ...


NO_ANSWER_ADVICE = "is it connected and powered, and is this its port?"
NO_BOARD_TRACKER = (
    "the board did not announce a tip tracker (no CAP_TRACKER in its HelloAck), and "
    "--tracker board takes the tip from it: use --tracker none (the tip estimated from "
    "the encoders; encoder-error trials only) or --tracker ndi (a tracker on this PC)"
)
NO_TRACKER_FOR_TASK = (
    "encoder with --tracker none: task-space error needs a tip tracker (use --tracker "
    "board, sim or ndi for it)"
)
"""What the refusal of error_source task without a tracker expects instead (the
InvalidParameter message reads "error_source = 'task' is not allowed: expected ...")."""
NO_HELLO_ADVICE = (
    "is it connected, powered and started (a virtual rig prints its address only once "
    "it answers), and is this its port?"
)
"""The first message of a session going unanswered is what a board that is still
booting (or a rig still compiling) looks like, so the fault says so."""


@dataclass(frozen=True)
class SerialLimits:
    """Host-side limits, enforced whatever the board does."""

    reply_timeout_s: float = 0.02
    """No answer to a command within this time is a fault."""
    bad_frames: int = 10
    """CRC or framing errors tolerated in one trial."""
    seq_gaps: int = 10
    """Board frames missing (by sequence number) tolerated in one trial."""
    tracker_invalid_s: float = 0.25
    """The tracker may report invalid samples for at most this long (a sample older
    than this counts as invalid). Not checked with ``--tracker none``."""
    rod_travel_m: float = 0.06
    """How far a rod may move from its rest length, either way."""
    rod_speed_m_s: float = 0.5
    """Fastest plausible rod speed (faster means a glitch or a runaway)."""
    voltage_v: float = 24.0
    """Largest voltage sent, whatever the controller asks. The board's own limit
    (HelloAck.voltage_limit_v) and the controller's are applied too: the lowest wins."""
    approach_speed_rad_s: float = 0.25
    """Speed of the move from where the arm is to the trial's start configuration."""

    def __post_init__(self) -> None:
        # A limit of 0 or less would not stop anything: the clamp min(lim, max(-lim, v))
        # then sends -|lim| on every motor whatever the controller asks.
        v = self.voltage_v
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1000:
            raise InvalidParameter("voltage_v", v, "a limit above 0 and at most 1000 V")


class SerialRobot:
    """A board on ``url`` (any pyserial URL: /dev/ttyUSB0, socket://host:port, ...)."""

    name = "serial"

    def __init__(self, url: str, geometry: Geometry | None = None, *, baudrate: int = 1_000_000,
                 limits: SerialLimits | None = None, watchdog_ms: int = 50,
                 tracker: str | TipTracker = "board",
                 tracker_options: Mapping[str, Any] | None = None) -> None:  # fmt: skip
        """``tracker``: where the tip comes from, a kind of ``trackers.TRACKER_KINDS``
        (board: the board's tracker, which it must announce), with ``tracker_options``
        (``trackers.load_tracker_config``), or a ``TipTracker``."""
        if not isinstance(url, str) or not url:
            raise InvalidParameter("serial_port", url, "a pyserial URL such as /dev/ttyUSB0")
        self.url = url
        self.geometry = geometry or Geometry()
        self.baudrate = baudrate
        self.limits = limits or SerialLimits()
        self.watchdog_ms = watchdog_ms
        self.tracker = (
            make_tracker(tracker, self.geometry, lambda: self.state[:4], tracker_options)
            if isinstance(tracker, str)
            else tracker
        )
        self.tip_times: list[float] = []
        """Per control step of the current trial (index = step), the time of the
        tip sample it used (host ``perf_counter`` s; NaN when it had no valid sample):
        beside ``encoder_times``, what tells how old the tip was against the rods."""
        self.encoder_times: list[float] = []
        """Per control step of the current trial, the board's time (s, ``board_time_us``)
        of the encoder sample it used."""
        self._port: _Port | None = None
        self._decoder = sp.FrameDecoder()
        self._seq_in = sp.SeqCounter()
        self._seq = 0
        self.hello: sp.HelloAck | None = None
        self.state = np.zeros(8)
        """[psi estimate (4), psi rate estimate (4)] for status views."""
        self._work = MeasuredStepWork(self.geometry)
        self._telemetry: sp.Telemetry | None = None
        self._rod_zero = np.zeros(6)
        self._rods = np.zeros(6)
        self._tip = np.zeros(3)
        self._tip_valid = False
        self._tracker_bad_since: float | None = None
        self._bad0 = 0
        self._gaps0 = 0
        self._wall0 = 0.0
        self._write_lock = threading.Lock()
        self._shut = False
        """Set by zero_outputs: nothing more goes out until the next trial's handshake."""
        self._voltage_limit = self.limits.voltage_v
        """The lower of the host's and the board's voltage limits (set by connect)."""
        self._owner: int | None = None
        self._silent_since: float | None = None
        self._used_time: int | None = None
        self.step_times: list[float] | None = None
        """Set to a list to collect each step's start (perf_counter), for benchmarks."""

    # -- connection ------------------------------------------------------------------
    def connect(self) -> sp.HelloAck:
        """Open the port and shake hands: version and capabilities checked, faults
        cleared, homed; nothing moves before this has succeeded.

        A zero_outputs (an emergency stop) from another thread at any point from the
        first line on ends the handshake with BackendFault: that is why the session is
        reopened first, before the seconds a cold compile in the warm-up can take.
        """
        with self._write_lock:
            self._shut = False
        self.close()
        self.warm_up()
        # A tracker on the host may take seconds to start (an NDI tracker probes its
        # ports): before the session opens, so the board's watchdog never waits for it.
        self.tracker.start()
        self._owner = threading.get_ident()
        try:
            import serial  # pyserial, only here
        except ImportError as err:  # pragma: no cover - it is a dependency
            raise BackendFault("pyserial is not installed (pip install pyserial)") from err
        try:
            self._port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=0,
                                               write_timeout=0.5)  # fmt: skip
        except (serial.SerialException, OSError, ValueError) as err:
            raise BackendFault(f"cannot open the serial port {self.url}: {err}") from None
        self._decoder = sp.FrameDecoder()
        self._seq_in = sp.SeqCounter()
        hello = self._request(sp.Hello(protocol_version=sp.PROTOCOL_VERSION,
                                       watchdog_ms=self.watchdog_ms), sp.HelloAck, 1.0,
                              advice=NO_HELLO_ADVICE)  # fmt: skip
        if hello.protocol_version != sp.PROTOCOL_VERSION:
            self.close()
            raise BackendFault(f"the board speaks protocol {hello.protocol_version}, "
                               f"vgc-lab speaks {sp.PROTOCOL_VERSION}: update one of them")  # fmt: skip
        if hello.motors != 6 or not hello.capabilities & sp.CAP_VOLTAGE:
            self.close()
            raise BackendFault(f"the board has {hello.motors} motors and capabilities "
                               f"{hello.capabilities:#x}; vgc-lab needs 6 motors in voltage mode")  # fmt: skip
        if not hello.voltage_limit_v > 0:
            self.close()
            raise BackendFault(f"the board announces a voltage limit of {hello.voltage_limit_v:g} "
                               "V; a board that can drive its motors announces one above 0 V")  # fmt: skip
        if self.tracker.kind == "board" and not hello.capabilities & sp.CAP_TRACKER:
            self.close()
            raise BackendFault(NO_BOARD_TRACKER)
        self.hello = hello
        self._voltage_limit = min(self.limits.voltage_v, hello.voltage_limit_v)
        self._rod_zero = np.array(hello.rod_zero_m)
        telemetry = self._request(sp.SetVoltages(volts=(0.0,) * 6), sp.Telemetry, 0.5)
        if telemetry.status & sp.ST_FAULT:
            self._request(sp.ClearFault(), sp.Ack, 0.5)
        if not telemetry.status & sp.ST_HOMED:
            if not hello.capabilities & sp.CAP_HOMING:
                raise BackendFault("the board is not homed and cannot home itself")
            # Homing declares the present pose the rest pose: the arm must be straight.
            self._request(sp.Home(), sp.Ack, 0.5)
        self._take(self._request(sp.SetVoltages(volts=(0.0,) * 6), sp.Telemetry, 0.5))
        psi = np.zeros(4)
        w = self._work
        _estimate_config(self._rods, psi, w.g, w.length, w.rod_jac, w.jtj, w.jtr, w.work, w.step,
                         30)  # fmt: skip
        self.state[:4] = psi
        return hello

    def warm_up(self) -> None:
        """Run the compiled step once before the port opens: a first call compiles (or
        loads from cache) for up to seconds, which the board's watchdog would not wait.
        ``connect`` calls it; tests call it to fill the compile cache."""
        w = self._work
        servo = ServoState()
        psi = np.zeros(4)
        rods = rod_lengths(self.geometry, psi)
        _measured_step(Controller(PIDGains(1.0, 0.0, 0.0)).packed(), 1e-3, rods, np.zeros(3),
                       False, psi, w.g, rods, tip_position(self.geometry, psi),
                       np.array([1.0, 0.0, 0.0]), servo.integral, servo.prev_error,
                       servo.flags, *w.step_args())  # fmt: skip
        _estimate_config(rods, psi, w.g, w.length, w.rod_jac, w.jtj, w.jtr, w.work, w.step, 1)
        rod_lengths_batch(self.geometry, np.zeros((2, 4)))
        tip_position_batch(self.geometry, np.zeros((2, 4)))

    def close(self) -> None:
        """Close the port (the tracker stays started: the next trial reopens the port)."""
        if self._port is not None:
            with contextlib.suppress(Exception):
                self._port.close()
        self._port = None

    def shutdown(self) -> None:
        """Close the port and the tip tracker: the backend is done (the end of `vgc
        run`, of the server's robot process)."""
        self.close()
        self.tracker.close()

    def check_controller(self, controller: Controller) -> None:
        """Refuse, before anything moves, a servo this backend cannot feed: task-space
        error with no tip tracker (the error would be the model's own estimate)."""
        if self.tracker.kind == "none" and controller.settings.error_source == "task":
            raise InvalidParameter("error_source", "task", NO_TRACKER_FOR_TASK)

    @property
    def connected(self) -> bool:
        return self._port is not None

    # -- frames ------------------------------------------------------------------------
    def _send(self, message: sp.Message, zero: bool = False) -> int:
        """Write one frame; after zero_outputs only its own zero command (``zero``)."""
        with self._write_lock:  # zero_outputs may come from another thread (e-stop)
            if self._shut and not zero:
                raise BackendFault("the outputs were zeroed: this session is over, nothing "
                                   "more is sent until the next trial's handshake")  # fmt: skip
            port = self._port
            if port is None:
                raise BackendFault(f"the serial port {self.url} is not open")
            seq = self._seq
            self._seq = (self._seq + 1) & 0xFFFF
            try:
                port.write(sp.encode_frame(message, seq))
            except Exception as err:
                raise BackendFault(f"the serial port {self.url} failed on write: {err}") from None
        return seq

    def _receive(self, kind: type[_M], deadline: float, reply_to: int | None = None,
                 give_up: bool = True, what: str = "",
                 advice: str = NO_ANSWER_ADVICE) -> _M | None:  # fmt: skip
        """The answer of type ``kind`` (to command ``reply_to`` if given: a late answer to
        an earlier command is kept only as a fallback). At the deadline: the newest
        answer seen, else a timeout fault (``give_up``) or None. A board Fault frame
        raises at once."""
        newest: _M | None = None
        while True:
            port = self._port
            if port is None:
                raise BackendFault(f"the serial port {self.url} is not open")
            try:
                data = port.read(4096)
            except Exception as err:
                self.close()
                raise BackendFault(f"the serial port {self.url} vanished: {err}") from None
            if data:
                # Every frame of the chunk is looked at, also after the answer: a host that
                # read late gets the answer and the Fault frame that followed it at once,
                # and returning at the answer lost the Fault (the next step then saw only
                # ST_FAULT, without the board's reason) and counted it as a sequence gap.
                answer: _M | None = None
                for seq, message in self._decoder.feed(data):
                    self._seq_in.update(seq)
                    if isinstance(message, sp.Fault):
                        code = _fault_name(message.code)
                        raise BackendFault(f"the board reported a fault ({code}): {message.text}")
                    if answer is None and isinstance(message, kind):
                        if reply_to is None or getattr(message, "ack_seq", reply_to) == reply_to:
                            answer = message
                        else:
                            newest = message
                if answer is not None:
                    return answer
            self._check_link()
            if time.perf_counter() > deadline:
                if newest is not None or not give_up:
                    return newest
                raise BackendFault(f"no answer from the board {what} (timeout): {advice}")
            time.sleep(0.00005)

    def _request(self, message: sp.Message, kind: type[_M], timeout_s: float, tries: int = 4,
                 advice: str = NO_ANSWER_ADVICE) -> _M:  # fmt: skip
        """Send and wait for the answer; a lost frame is sent again (set-up messages are
        idempotent), ``tries`` times within ``timeout_s`` in all. ``advice`` ends the
        fault's message when no answer comes: what the operator should check."""
        what = f"to {type(message).__name__} within {timeout_s * 1000:.0f} ms ({tries} tries)"
        for attempt in range(tries):
            self._send(message)
            deadline = time.perf_counter() + timeout_s / tries
            last = attempt == tries - 1  # the last try raises BackendFault at its deadline
            answer = self._receive(kind, deadline, give_up=last, what=what, advice=advice)
            if answer is not None or last:
                assert answer is not None  # the last try (give_up) raises rather than return None
                return answer
        raise AssertionError(f"tries = {tries}: at least one try is needed")

    def _check_link(self) -> None:
        bad = self._decoder.crc_errors + self._decoder.framing_errors - self._bad0
        if bad > self.limits.bad_frames:
            raise BackendFault(f"{bad} corrupted frames from the board (CRC or framing errors; "
                               f"at most {self.limits.bad_frames} allowed): a noisy link")  # fmt: skip
        gaps = self._seq_in.gaps_total - self._gaps0
        if gaps > self.limits.seq_gaps:
            raise BackendFault(f"{gaps} frames from the board went missing (sequence gaps; at "
                               f"most {self.limits.seq_gaps} allowed)")  # fmt: skip

    def _take(self, t: sp.Telemetry) -> None:
        """Check and keep one telemetry frame as the latest measurement."""
        if t.status & sp.ST_FAULT:
            why = "watchdog" if t.status & sp.ST_WATCHDOG else "a latched fault"
            raise BackendFault(f"the board has stopped its outputs ({why})")
        hello = self.hello
        assert hello is not None  # set by connect before any telemetry is taken
        rods = np.array(sp.rod_lengths(t.counts, hello.counts_per_m, hello.rod_zero_m))
        lim = self.limits
        travel = np.abs(rods - self._rod_zero)
        if np.any(travel > lim.rod_travel_m):
            j = int(np.argmax(travel))
            raise BackendFault(f"rod {j + 1} is {travel[j] * 1000:.1f} mm from its rest length "
                               f"(travel limit {lim.rod_travel_m * 1000:.0f} mm)")  # fmt: skip
        self._rods = rods
        if isinstance(self.tracker, BoardTracker):
            self.tracker.update(t.tip_m, bool(t.status & sp.ST_TRACKER_VALID), time.perf_counter())
        self._telemetry = t

    def _take_tip(self) -> None:
        """The tracker's latest sample as this step's tip; a monitored tracker invalid
        (or its sample too old) for longer than the limit is a fault."""
        sample = self.tracker.latest()
        now = time.perf_counter()
        limit = self.limits.tracker_invalid_s
        self._tip_valid = sample.valid and now - sample.t <= limit
        self.tip_times.append(sample.t if self._tip_valid else math.nan)
        if self._tip_valid:
            self._tip = sample.tip
            self._tracker_bad_since = None
        elif not self.tracker.monitored:  # no tracker: nothing to lose
            return
        elif self._tracker_bad_since is None:
            self._tracker_bad_since = now
        elif now - self._tracker_bad_since > limit:
            raise BackendFault(f"the tip tracker has been invalid for more than "
                               f"{limit * 1000:.0f} ms (--tracker {self.tracker.kind})")  # fmt: skip

    def sample_times(self) -> dict[str, np.ndarray]:
        """When each control step's samples were taken (``tip_times``,
        ``encoder_times``), for the recording's sample_times.npz."""
        return {"tip_time_s": np.array(self.tip_times, dtype=float),
                "encoder_time_s": np.array(self.encoder_times, dtype=float)}  # fmt: skip

    # -- Backend interface ---------------------------------------------------------------
    def prepare(self, plan: TrialPlan) -> np.ndarray:
        """Connect (if needed), then move the arm from where it is to the plan's start
        configuration under a PID servo, and return its integral (the holding voltages)
        as the trial's preload."""
        self.connect()  # every trial starts with a fresh handshake (faults cleared, checked)
        self._bad0 = self._decoder.crc_errors + self._decoder.framing_errors
        self._gaps0 = self._seq_in.gaps_total
        self._silent_since = None
        self._used_time = None
        self._tracker_bad_since = None
        self.tip_times, self.encoder_times = [], []
        return self._approach(plan)

    def _approach(self, plan: TrialPlan) -> np.ndarray:
        start, goal = self.state[:4].copy(), plan.start_config
        distance = float(np.max(np.abs(goal - start)))
        duration = max(1.0, distance / self.limits.approach_speed_rad_s)
        n_move = int(math.ceil(duration * plan.rate_hz))
        n_hold = int(math.ceil(0.5 * plan.rate_hz))
        s = np.minimum(np.arange(1, n_move + n_hold + 1) / n_move, 1.0)
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # min-jerk
        configs = start + blend[:, None] * (goal - start)
        rods = rod_lengths_batch(self.geometry, configs)
        tips = tip_position_batch(self.geometry, configs)
        direction = np.diff(tips, axis=0, prepend=tips[:1])
        norms = np.linalg.norm(direction, axis=1, keepdims=True)
        direction = np.where(norms > 1e-12, direction / np.maximum(norms, 1e-12), [0, 0, 1.0])
        servo = ServoState()
        gains = PIDGains(kp=200.0, ki=25.0, kd=4.0)  # the paper's step gains (Sec. 3.3.2)
        approach = Controller(gains, ServoSettings(preload_integral=False))
        self._request(sp.Heartbeat(), sp.Ack, 0.5)  # feed the watchdog after the set-up
        self._wall0 = time.perf_counter()
        c = self._packed(approach)
        for k in range(len(configs)):
            self._step(c, servo, plan.dt, k, rods[k], tips[k], direction[k])
        return servo.integral.copy()

    def run_block(self, controller: Controller, servo: ServoState, plan: TrialPlan,
                  out: SampleBlock) -> None:  # fmt: skip
        if out.first == 0:
            try:  # wire_trial asked before anything moved; this is the backstop
                self.check_controller(controller)
            except InvalidParameter as err:
                raise BackendFault(str(err)) from None
            self.tip_times, self.encoder_times = [], []  # from here on, index = trial step
            self._wall0 = time.perf_counter()
        c = self._packed(controller)
        for i in range(len(out)):
            k = out.first + i
            lam, kp, kd = self._step(c, servo, plan.dt, k, plan.rods_desired[k],
                                     plan.x_desired[k], plan.direction[k])  # fmt: skip
            w = self._work
            out.x_actual[i] = w.tip
            out.rods_actual[i] = self._rods
            out.voltage[i] = w.u
            out.config[i] = self.state[:4]
            out.lambda_vec[i] = w.lam
            out.lambda_norm[i], out.kp[i], out.kd[i] = lam, kp, kd
        n, k0 = len(out), out.first
        out.t[:] = plan.t[k0 : k0 + n]
        out.x_desired[:] = plan.x_desired[k0 : k0 + n]
        out.rods_desired[:] = plan.rods_desired[k0 : k0 + n]
        out.ki[:] = c[C_KI]

    def _packed(self, controller: Controller) -> np.ndarray:
        """The packed controller, saturating at the lowest of its own, the host's and the
        board's voltage limits: the servo then knows where its output stops (its
        anti-windup holds the integral there) and records what is really sent."""
        c = controller.packed()
        c[C_UMAX] = min(c[C_UMAX], self._voltage_limit)
        return c

    def _step(self, c: np.ndarray, servo: ServoState, dt: float, k: int,
              rods_des: np.ndarray, tip_des: np.ndarray, direction: np.ndarray) -> tuple:  # fmt: skip
        """One paced control step (``c``: the packed controller): compute from the latest
        measurement, command, read."""
        deadline = self._wall0 + k * dt
        while (lag := deadline - time.perf_counter()) > 0:
            time.sleep(lag if lag > 0.0005 else 0)
        if self.step_times is not None:
            self.step_times.append(time.perf_counter())
        w = self._work
        psi = self.state[:4].copy()
        # The servo's derivative and integral run on the time that really passed between
        # the measurements (the board's clock), not the nominal period: after a late
        # step, a nominal dt would multiply the derivative kick by the lateness.
        sample_dt = dt
        t_now = self._telemetry.board_time_us if self._telemetry is not None else None
        if t_now is not None and self._used_time is not None:
            elapsed = ((t_now - self._used_time) & 0xFFFFFFFF) / 1e6
            if elapsed > 0:
                sample_dt = min(max(elapsed, 0.2 * dt), 50 * dt)
        self._used_time = t_now
        self.encoder_times.append(math.nan if t_now is None else t_now / 1e6)
        self._take_tip()
        lam, kp, kd = _measured_step(
            c, sample_dt, self._rods, self._tip, self._tip_valid, psi, w.g,
            rods_des, tip_des, direction, servo.integral, servo.prev_error, servo.flags,
            *w.step_args(),
        )  # fmt: skip
        self.state[4:] = (psi - self.state[:4]) / sample_dt
        self.state[:4] = psi
        lim = self._voltage_limit  # again here, whatever ``c`` says: nothing above it goes out
        volts = tuple(float(min(lim, max(-lim, v))) for v in w.u)
        previous = self._rods.copy()
        previous_t = self._telemetry.board_time_us if self._telemetry is not None else None
        seq = self._send(sp.SetVoltages(volts=cast(sp.Floats6, volts)))  # six motors: len(w.u)
        # Wait for the answer until shortly before the next step. A lost or corrupted
        # answer is tolerated (the next step reuses this measurement, and the link
        # counters grow); silence longer than reply_timeout_s is a fault.
        now = time.perf_counter()
        wait_until = max(deadline + 0.8 * dt, now + 0.0002)
        reply = self._receive(sp.Telemetry, wait_until, reply_to=seq, give_up=False)
        if reply is None:
            self._silent_since = self._silent_since or now
            if time.perf_counter() - self._silent_since > self.limits.reply_timeout_s:
                raise BackendFault(
                    f"no answer from the board for {self.limits.reply_timeout_s * 1000:.0f} ms "
                    "(timeout): a stalled board or a lost connection"
                )
            return lam, kp, kd
        self._silent_since = None
        self._take(reply)
        # Speed over the board's own clock between the two samples (the host may have
        # been late; the board's timestamps say how far apart the samples really are).
        elapsed = (
            dt if previous_t is None else ((reply.board_time_us - previous_t) & 0xFFFFFFFF) / 1e6
        )
        speed = float(np.max(np.abs(self._rods - previous))) / max(elapsed, dt)
        if speed > self.limits.rod_speed_m_s:
            raise BackendFault(f"a rod moved at {speed:.4g} m/s (limit "
                               f"{self.limits.rod_speed_m_s:g} m/s): stopped")  # fmt: skip
        return lam, kp, kd

    def zero_outputs(self) -> None:
        """Command zero volts now, from any thread (the board's watchdog is the backstop).
        Nothing goes out after this but the zero command itself; the session ends and
        the next trial shakes hands again.

        The session is marked over under the write lock before the zero is written, so
        a control step on another thread either wrote its voltages before (and the zero
        follows them on the wire) or finds the session over and raises BackendFault. It
        is marked over also with the port closed: an emergency stop during a handshake
        must end that handshake, not be forgotten by it.
        """
        with self._write_lock:
            self._shut = True
        if self._port is None:
            return
        with contextlib.suppress(BackendFault):
            self._send(sp.SetVoltages(volts=(0.0,) * 6), zero=True)
        if threading.get_ident() == self._owner:
            self.close()  # from another thread, the control thread closes at its next step

    def describe(self) -> dict[str, object]:
        hello = self.hello
        return {
            "backend": self.name,
            "port": self.url,
            "geometry": self.geometry.to_dict(),
            "board": None if hello is None else {
                "firmware": hello.firmware, "protocol_version": hello.protocol_version,
                "counts_per_m": hello.counts_per_m, "watchdog_ms": hello.watchdog_ms,
                "voltage_limit_v": hello.voltage_limit_v,
            },
            "state": None if self._telemetry is None else {
                "homed": bool(self._telemetry.status & sp.ST_HOMED),
                "fault_latched": bool(self._telemetry.status & sp.ST_FAULT),
                "tracker_valid": bool(self._telemetry.status & sp.ST_TRACKER_VALID),
                "outputs_on": bool(self._telemetry.status & sp.ST_OUTPUTS_ON),
            },
            "tip_source": self.tracker.tip_source,
            "tracker": self.tracker.describe(),
            "connected": self.connected,
            "limits": self.limits.__dict__,
            "link": {"frames_ok": self._decoder.frames_ok, "crc_errors": self._decoder.crc_errors,
                     "framing_errors": self._decoder.framing_errors,
                     "seq_gaps": self._seq_in.gaps_total},
        }  # fmt: skip


def _fault_name(code: int) -> str:
    try:
        return sp.FaultCode(code).name
    except ValueError:
        return f"code {code}"
