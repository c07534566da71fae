"""The virtual rig: a motor-controller board emulated in software, speaking the wire
protocol (docs/serial-protocol.md) over a pseudo-terminal or a loopback TCP socket.

Behind the protocol runs the simulated arm in real time: commands set the six motor
voltages (held between commands), the plant integrates to the wall clock in 1 ms steps,
encoders quantise rod lengths to ``counts_per_m``, and a tracker samples the tip at
``tracker_hz`` with Gaussian noise and its own timestamps (``tracker=False``: a board
without one, which announces no CAP_TRACKER and never sets ST_TRACKER_VALID). The board's watchdog zeroes
the outputs and latches a fault when commands stop. Faults can be injected (``RigFaults``)
so that the host's handling of each is tested without hardware. Every command the rig
receives can be logged with its time (``command_log``), so that a test can check what
the host sent: never a voltage after a zeroing, never one above a limit.

It needs no pyserial: the rig owns the master side of a pty (``os.openpty``) or a
listening socket; the host opens the other side with pyserial as it would a real board.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import select
import socket
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO, cast

import numpy as np

from .. import serial_protocol as sp
from ..dynamics import ArmDynamics
from ..geometry import Geometry
from ..kinematics import rod_lengths, tip_position
from .simulator import Simulator

__all__ = ["VirtualRig", "RigFaults", "parse_fault"]

PLANT_STEP_S = 1e-3
VOLTAGE_LIMIT_MAX_V = 1000.0
"""Largest voltage limit a rig takes (the servos' own upper bound)."""

RIG_DYNAMICS = ArmDynamics(damping_per="platform")
"""The emulated board's arm: Table 1's dampers read as one per platform (n c), the
model's reading before Eq. 16's became the simulator's default. The serial loop adds
what the simulator's does not (the board's sample latency, encoder counts, the rod
speed limit); with Eq. 16's three times lighter damping the paper's PID through that
loop runs at the edge of stability (a clean CI run aborted the rig's circle at 230 mm
and tripped the 0.5 m/s rod-speed limit once in two runs), and the rig is there to
exercise the serial path, not the model's damping reading. `vgc rig
--arm-damping-per coordinate` runs the lighter arm."""


@dataclass
class RigFaults:
    """Faults to inject (times are seconds since the first motion command)."""

    drop: float = 0.0
    """Probability that an outgoing frame is not sent."""
    corrupt: float = 0.0
    """Probability that one byte of an outgoing frame is flipped."""
    delay_ms: float = 0.0
    """Extra delay before every reply."""
    stall_at: float | None = None
    """From this time on the board reads commands but answers nothing (a hung board)."""
    vanish_at: float | None = None
    """At this time the port disappears (the pty or socket is closed)."""
    tracker_dropout: tuple[float, float] | None = None
    """(start, duration): the tracker reports invalid samples in this window."""
    board_fault_at: float | None = None
    """At this time the board latches a DRIVE fault (outputs zeroed)."""

    def describe(self) -> str:
        active = {k: v for k, v in self.__dict__.items() if v not in (0.0, None)}
        return ", ".join(f"{k}={v}" for k, v in active.items()) or "none"


FAULT_HELP = ("drop=P, corrupt=P, delay=MS, stall=T, vanish=T, tracker-dropout=T:DURATION, "
              "board-fault=T (P a probability, T seconds after the first motion command)")  # fmt: skip


def parse_fault(text: str, faults: RigFaults) -> None:
    """Apply one ``--fault`` option (``kind=value``) to ``faults``; ValueError if bad."""
    kind, _, value = text.partition("=")
    try:
        if kind in ("drop", "corrupt"):
            p = float(value)
            if not 0.0 <= p <= 1.0:
                raise ValueError
            setattr(faults, kind, p)
        elif kind == "delay":
            faults.delay_ms = float(value)
        elif kind in ("stall", "vanish", "board-fault"):
            attr = {"stall": "stall_at", "vanish": "vanish_at", "board-fault": "board_fault_at"}
            setattr(faults, attr[kind], float(value))
        elif kind == "tracker-dropout":
            start, _, duration = value.partition(":")
            faults.tracker_dropout = (float(start), float(duration or "1"))
        else:
            raise ValueError
    except ValueError:
        raise ValueError(f"--fault {text!r} is not allowed: expected one of {FAULT_HELP}") from None


def _open_log(path: Path) -> TextIO:
    """The command log, line-buffered: each command reaches the file as it is handled,
    for a reader watching it while the rig runs. OSError if it cannot be written."""
    return open(path, "w", buffering=1, encoding="utf-8")  # noqa: SIM115 - closed by stop()


@dataclass
class _Board:
    """What the board knows and holds (its registers, in SI units)."""

    watchdog_ms: int = 50
    volts: np.ndarray = field(default_factory=lambda: np.zeros(6))
    homed: bool = False
    fault: int = 0
    watchdog_tripped: bool = False
    last_command: float = 0.0
    outputs_on: bool = False
    armed: bool = False
    """The watchdog runs once a motion command or heartbeat arrived after a Hello."""
    ack_seq: int = 0
    """Sequence number of the last motion command applied."""
    home_counts: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=np.int64))


class VirtualRig:
    """The emulated board and arm. ``open_pty()`` or ``open_tcp()``, then ``run()`` (or
    ``start()`` for a background thread) until ``stop()``."""

    def __init__(
        self,
        simulator: Simulator | None = None,
        *,
        counts_per_m: int = 1_000_000,
        tracker_hz: float = 80.0,
        tracker_noise_m: float = 1e-4,
        voltage_limit_v: float = 24.0,
        faults: RigFaults | None = None,
        seed: int = 0,
        command_log: str | os.PathLike[str] | None = None,
        tracker: bool = True,
    ) -> None:
        if (isinstance(voltage_limit_v, bool) or not isinstance(voltage_limit_v, (int, float))
                or not 0 < voltage_limit_v <= VOLTAGE_LIMIT_MAX_V):  # fmt: skip
            raise ValueError(f"voltage_limit_v = {voltage_limit_v!r} is not allowed: a limit above "
                             f"0 and at most {VOLTAGE_LIMIT_MAX_V:g} V")  # fmt: skip
        self.sim = simulator or Simulator(dynamics=RIG_DYNAMICS)
        self.geometry: Geometry = self.sim.geometry
        self.counts_per_m = int(counts_per_m)
        self.tracker_hz = float(tracker_hz)
        self.tracker_noise_m = float(tracker_noise_m)
        self.has_tracker = bool(tracker)
        """False: a board without a tip tracker (for hosts with --tracker none|sim|ndi)."""
        self.voltage_limit_v = float(voltage_limit_v)
        self.faults = faults or RigFaults()
        self._rng = random.Random(seed)
        self._np_rng = np.random.default_rng(seed)
        self.rod_zero_m = rod_lengths(self.geometry, np.zeros(4))
        """Rod lengths of the straight arm: the lengths at encoder count zero once homed."""
        self.board = _Board()
        self.sim.reset(np.zeros(4))
        self._decoder = sp.FrameDecoder()
        self._seq = 0
        self._fd: int | None = None
        self._slave_fd: int | None = None
        self._listener: socket.socket | None = None
        self._conn: socket.socket | None = None
        self.address: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t_sim = 0.0
        self._t0 = time.monotonic()
        self._motion_t0: float | None = None
        self._tracker_next = 0.0
        self._tracker = (np.zeros(3), 0, False)
        self.commands_applied = 0
        self.vanished = False
        self.events: list[tuple[float, str]] = []
        """(rig time, what happened): watchdog trips, injected faults (for tests)."""
        self._warm = False
        self.command_log = None if command_log is None else Path(command_log)
        self._log = None if self.command_log is None else _open_log(self.command_log)

    # -- transports --------------------------------------------------------------
    def open_pty(self) -> str:
        """A pseudo-terminal; returns the path the host opens (e.g. /dev/pts/3)."""
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        self._fd, self._slave_fd = master, slave
        self.address = os.ttyname(slave)
        return self.address

    def open_tcp(self, port: int = 0) -> str:
        """A loopback TCP socket; returns the pyserial URL (socket://127.0.0.1:PORT)."""
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", port))
        self._listener.listen(1)
        self.address = f"socket://127.0.0.1:{self._listener.getsockname()[1]}"
        return self.address

    # -- running -----------------------------------------------------------------
    def warm_up(self) -> None:
        """Run once, before serving, the compiled code that handling a command runs (the
        plant, the encoders, the tracker), leaving the arm and the board as they were.

        A first call compiles it (a minute or more on a slow machine with an empty
        cache) or loads it from the cache (about a second): inside ``run`` that would
        leave the host's Hello unanswered and trip the watchdog. So the address is
        handed out only after this (``start`` and ``vgc rig`` call it first).
        """
        if self._warm:
            return
        state, time_s = self.sim.state.copy(), self.sim.time_s
        self.sim.advance(np.zeros(6), PLANT_STEP_S)
        self.sim.state[:], self.sim.time_s = state, time_s
        tip = tip_position(self.geometry, self.sim.state[:4])
        telemetry = sp.Telemetry(board_time_us=0, ack_seq=0, counts=self.counts(),
                                 tip_m=cast(sp.Vec3, tuple(float(v) for v in tip)), tip_time_us=0,
                                 status=0)  # fmt: skip
        sp.FrameDecoder().feed(sp.encode_frame(telemetry, 0))
        self._warm = True

    def start(self) -> None:
        """Warm up, then serve on a background thread."""
        self.warm_up()
        self._thread = threading.Thread(target=self.run, name="virtual-rig", daemon=True)
        self._thread.start()

    def request_stop(self) -> None:
        """Ask ``run`` to return (safe from a signal handler)."""
        self._stop.set()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
        self._close()
        if self._log is not None:
            self._log.close()

    def run(self) -> None:
        """Serve the host until stopped (or until an injected vanish)."""
        self.warm_up()
        self._t0 = time.monotonic()
        while not self._stop.is_set():
            fd = self._readable_fd()
            if fd is None:
                if self.vanished:
                    return
                continue
            ready, _, _ = select.select([fd], [], [], PLANT_STEP_S)
            now = self.now()
            self._advance_plant(now)
            self._check_watchdog(now)
            self._check_scheduled_faults(now)
            if self.vanished:
                return
            if ready:
                data = self._read(fd)
                if data is None:  # the host closed a TCP connection: wait for the next
                    continue
                for seq, message in self._decoder.feed(data):
                    self._handle(seq, message)

    def now(self) -> float:
        return time.monotonic() - self._t0

    def _readable_fd(self) -> int | None:
        if self._fd is not None:
            return self._fd
        if self._listener is None:
            return None
        if self._conn is None:
            ready, _, _ = select.select([self._listener], [], [], 0.05)
            if not ready:
                self._advance_plant(self.now())
                return None
            self._conn, _ = self._listener.accept()
            self._conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return self._conn.fileno()

    def _read(self, fd: int) -> bytes | None:
        try:
            data = os.read(fd, 4096) if self._conn is None else self._conn.recv(4096)
        except OSError:
            data = b""
        if not data and self._conn is not None:
            self._conn.close()
            self._conn = None
            return None
        return data

    def _write(self, frame: bytes) -> None:
        if self.faults.drop and self._rng.random() < self.faults.drop:
            return
        if self.faults.corrupt and self._rng.random() < self.faults.corrupt:
            b = bytearray(frame)
            i = self._rng.randrange(len(b) - 1)
            b[i] ^= 1 << self._rng.randrange(8)
            frame = bytes(b)
        with contextlib.suppress(OSError):
            if self._conn is not None:
                self._conn.sendall(frame)
            elif self._fd is not None:
                os.write(self._fd, frame)

    def _send(self, message: sp.Message) -> None:
        if self._stalled():
            return
        if self.faults.delay_ms:
            time.sleep(self.faults.delay_ms / 1000)
        self._write(sp.encode_frame(message, self._seq))
        self._seq = (self._seq + 1) & 0xFFFF

    def _close(self) -> None:
        for fd in (self._fd, self._slave_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._fd = self._slave_fd = None
        for s in (self._conn, self._listener):
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()
        self._conn = self._listener = None

    # -- the plant -----------------------------------------------------------------
    def _advance_plant(self, now: float) -> None:
        volts = self.board.volts if self.board.outputs_on else np.zeros(6)
        steps = int((now - self._t_sim) / PLANT_STEP_S)
        if steps > 200:  # the rig itself was descheduled: do not spend seconds catching up
            self._t_sim = now - 200 * PLANT_STEP_S
            steps = 200
        for _ in range(steps):
            self.sim.advance(volts, PLANT_STEP_S)
            self._t_sim += PLANT_STEP_S

    def _raw_counts(self) -> np.ndarray:
        """Encoder counts before homing: encoder length over the straight arm's rod
        length, quantised (with a two-mass drive the encoder reads the motor side)."""
        lengths = self.sim.encoder_lengths()
        return np.rint((lengths - self.rod_zero_m) * self.counts_per_m).astype(np.int64)

    def counts(self) -> sp.Ints6:
        """What the encoders report (relative to where the board was homed)."""
        return cast(sp.Ints6, tuple(int(v) for v in self._raw_counts() - self.board.home_counts))

    def _tracker_sample(self, now: float) -> tuple[np.ndarray, int, bool]:
        if not self.has_tracker:
            return self._tracker  # zeros, time 0, never valid
        if now >= self._tracker_next:
            self._tracker_next = now + 1.0 / self.tracker_hz
            tip = tip_position(self.geometry, self.sim.state[:4])
            noisy = tip + self._np_rng.normal(0.0, self.tracker_noise_m, 3)
            self._tracker = (noisy, int(now * 1e6) & 0xFFFFFFFF, not self._in_dropout(now))
        return self._tracker

    def _in_dropout(self, now: float) -> bool:
        window = self.faults.tracker_dropout
        t = self._since_motion(now)
        return window is not None and t is not None and window[0] <= t < window[0] + window[1]

    # -- the board -----------------------------------------------------------------
    def _status(self, now: float, tracker_valid: bool) -> int:
        st = 0
        st |= sp.ST_HOMED if self.board.homed else 0
        # A sample taken before a dropout began is invalid from the dropout on.
        st |= sp.ST_TRACKER_VALID if tracker_valid and not self._in_dropout(now) else 0
        st |= sp.ST_FAULT if self.board.fault else 0
        st |= sp.ST_WATCHDOG if self.board.watchdog_tripped else 0
        st |= sp.ST_OUTPUTS_ON if self.board.outputs_on else 0
        return st

    def _telemetry(self, ack_seq: int) -> sp.Telemetry:
        now = self.now()
        tip, tip_t, valid = self._tracker_sample(now)
        return sp.Telemetry(board_time_us=int(now * 1e6) & 0xFFFFFFFF, ack_seq=ack_seq,
                            counts=self.counts(), tip_m=cast(sp.Vec3, tuple(float(v) for v in tip)),
                            tip_time_us=tip_t, status=self._status(now, valid))  # fmt: skip

    def _latch(self, code: sp.FaultCode, text: str) -> None:
        """Latch a fault (only the first since the last ClearFault) and report it."""
        if self.board.fault:
            return
        self.board.fault = int(code)
        self.board.outputs_on = False
        self.board.volts = np.zeros(6)
        self.events.append((self.now(), f"fault {code.name}: {text}"))
        self._send(sp.Fault(code=int(code), text=text))

    def _check_watchdog(self, now: float) -> None:
        b = self.board
        if b.armed and not b.fault and now - b.last_command > b.watchdog_ms / 1000.0:
            b.watchdog_tripped = True
            self._latch(sp.FaultCode.WATCHDOG,
                        f"no command for {b.watchdog_ms} ms: outputs zeroed")  # fmt: skip

    def _since_motion(self, now: float) -> float | None:
        return None if self._motion_t0 is None else now - self._motion_t0

    def _stalled(self) -> bool:
        t = self._since_motion(self.now())
        return self.faults.stall_at is not None and t is not None and t >= self.faults.stall_at

    def _check_scheduled_faults(self, now: float) -> None:
        t = self._since_motion(now)
        if t is None:
            return
        f = self.faults
        if f.vanish_at is not None and t >= f.vanish_at and not self.vanished:
            self.vanished = True
            self.board.outputs_on = False
            self.events.append((now, "port vanished"))
            self._close()
        if f.board_fault_at is not None and t >= f.board_fault_at and not self.board.fault:
            f.board_fault_at = None  # once
            self._latch(sp.FaultCode.DRIVE, "motor drive 3 over current (injected)")

    def _handle(self, seq: int, message: sp.Message) -> None:
        """The board's side of docs/serial-protocol.md: one answer per command."""
        b, now = self.board, self.now()
        if self._log is not None:
            self._log_command(seq, message)
        if isinstance(message, sp.Hello):
            b.outputs_on, b.volts, b.armed = False, np.zeros(6), False  # Hello: safe state
            if message.protocol_version != sp.PROTOCOL_VERSION:
                self._latch(sp.FaultCode.OTHER,
                            f"protocol version {message.protocol_version} not supported")  # fmt: skip
                return
            b.watchdog_ms = message.watchdog_ms
            caps = sp.CAP_VOLTAGE | sp.CAP_HOMING | (sp.CAP_TRACKER if self.has_tracker else 0)
            self._send(sp.HelloAck(
                protocol_version=sp.PROTOCOL_VERSION, motors=6, capabilities=caps,
                counts_per_m=self.counts_per_m,
                rod_zero_m=cast(sp.Floats6, tuple(float(v) for v in self.rod_zero_m)),
                watchdog_ms=b.watchdog_ms,
                voltage_limit_v=self.voltage_limit_v, firmware="vgc-rig 1",
            ))  # fmt: skip
        elif isinstance(message, sp.SetVoltages):
            b.last_command, b.armed = now, True
            if not b.fault:
                volts = np.clip(np.array(message.volts, dtype=float), -self.voltage_limit_v,
                                self.voltage_limit_v)  # fmt: skip
                b.volts, b.outputs_on, b.ack_seq = volts, True, seq
                if self._motion_t0 is None and np.any(volts != 0.0):
                    self._motion_t0 = now
                self.commands_applied += 1
            self._send(self._telemetry(b.ack_seq))
        elif isinstance(message, sp.SetRodSetpoints):
            b.last_command, b.armed = now, True
            if not b.fault:
                self._latch(sp.FaultCode.OTHER, "rod setpoints are not supported by this board")
            self._send(self._telemetry(b.ack_seq))
        elif isinstance(message, sp.Heartbeat):
            b.last_command, b.armed = now, True
            self._send(sp.Ack(acked_seq=seq, acked_type=sp.TYPE_HEARTBEAT))
        elif isinstance(message, sp.ClearFault):
            b.fault, b.watchdog_tripped, b.last_command = 0, False, now
            self._send(sp.Ack(acked_seq=seq, acked_type=sp.TYPE_CLEAR_FAULT))
        elif isinstance(message, sp.Home):
            b.home_counts = self._raw_counts()
            b.homed = True
            self._send(sp.Ack(acked_seq=seq, acked_type=sp.TYPE_HOME))
        # Board-to-host messages sent to the board are ignored (no answer).

    def _log_command(self, seq: int, message: sp.Message) -> None:
        """One JSON line per command received (docs/serial-protocol.md, the rig): its
        time on the machine's monotonic clock (comparable with ``time.monotonic()`` in
        another process), seq and type; for SetVoltages the six volts as received
        (before the board's clamp) and whether the board applies them."""
        entry: dict[str, object] = {"t": time.monotonic(), "seq": seq,
                                    "type": type(message).__name__}  # fmt: skip
        if isinstance(message, sp.SetVoltages):
            entry["volts"] = list(message.volts)
            entry["applied"] = not self.board.fault
        log = self._log
        assert log is not None  # called only with a command log open
        with contextlib.suppress(OSError, ValueError):  # a full disk must not stop the board
            log.write(json.dumps(entry) + "\n")

    # -- for tests and the CLI -------------------------------------------------------
    @property
    def outputs(self) -> np.ndarray:
        """The voltages the motors get now (zero when outputs are off)."""
        return self.board.volts.copy() if self.board.outputs_on else np.zeros(6)

    def describe(self) -> str:
        log = f", commands logged to {self.command_log}" if self.command_log else ""
        tracker = (f"tracker {self.tracker_hz:g} Hz (noise {self.tracker_noise_m * 1000:g} mm)"
                   if self.has_tracker else "no tracker (no CAP_TRACKER)")  # fmt: skip
        return (f"virtual rig at {self.address}: {self.counts_per_m:,} counts/m, {tracker}, voltage "
                f"limit {self.voltage_limit_v:g} V, watchdog {self.board.watchdog_ms} ms, "
                f"faults: {self.faults.describe()}{log}")  # fmt: skip
