"""The C firmware's board (firmware/build/host/vgc-board: the core and its simulated
rods) on a real pseudo-terminal, spoken to as a host does: pyserial and
vgc_core.serial_protocol byte by byte, and vgc_core's own serial backend."""

from __future__ import annotations

import random
import select
import signal
import subprocess
import time

import numpy as np
import pytest
import serial

from tests.firmware.conftest import BOARD, board_process
from vgc_core import serial_protocol as sp

pytestmark = pytest.mark.usefixtures("firmware_built")

REST = (0.435, 0.435, 0.435, 0.87, 0.87, 0.87)
"""vgc-lab's straight arm: the rest lengths vgc-board announces by default."""


class Link:
    """The host end of the pty: send frames, collect what comes back."""

    def __init__(self, address: str) -> None:
        self.port = serial.serial_for_url(address, baudrate=1_000_000, timeout=0)
        self.decoder = sp.FrameDecoder()
        self.seq = 0
        self.pending: list[sp.Message] = []
        """Received and not yet taken by wait_for (a Fault and its command's answer
        often arrive in one read)."""

    def send(self, message: sp.Message) -> int:
        seq = self.seq
        self.write(sp.encode_frame(message, seq))
        self.seq += 1
        return seq

    def write(self, data: bytes) -> None:
        self.port.write(data)

    def read(self, seconds: float) -> list[sp.Message]:
        out, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            data = self.port.read(4096)
            if data:
                out += [m for _s, m in self.decoder.feed(data)]
            else:
                time.sleep(0.0005)
        return out

    def wait_for(self, kind: type, seconds: float, after: str = ""):
        """The first message of type ``kind`` to arrive within ``seconds``."""
        end = time.monotonic() + seconds
        while True:
            while self.pending:
                m = self.pending.pop(0)
                if isinstance(m, kind):
                    return m
            if time.monotonic() > end:
                break
            self.pending += self.read(0.001)
        raise AssertionError(f"no {kind.__name__} {after} within {seconds:g} s")

    def ask(self, message: sp.Message, kind: type, seconds: float = 1.0):
        self.send(message)
        return self.wait_for(kind, seconds, f"answer to {message}")

    def drive(self, volts: tuple[float, ...], seconds: float) -> sp.Telemetry:
        """SetVoltages every ~2 ms for ``seconds``; the last Telemetry."""
        end = time.monotonic() + seconds
        t = self.ask(sp.SetVoltages(volts=volts), sp.Telemetry)
        while time.monotonic() < end:
            time.sleep(0.002)
            t = self.ask(sp.SetVoltages(volts=volts), sp.Telemetry)
        return t


@pytest.fixture
def board():
    """A default vgc-board and a host link to it; both closed on the way out."""
    with board_process() as (address, proc):
        link = Link(address)
        try:
            yield link, proc
        finally:
            link.port.close()


def counters(proc: subprocess.Popen) -> dict[str, int]:
    """The board's link counters, as it prints them on SIGUSR1."""
    proc.send_signal(signal.SIGUSR1)
    assert proc.stderr is not None
    ready, _, _ = select.select([proc.stderr], [], [], 5.0)
    assert ready, "vgc-board printed no counters after SIGUSR1"
    line = proc.stderr.readline()
    assert line.startswith("vgc-board: frames_ok="), line
    return {k: int(v) for k, v in (item.split("=") for item in line.split()[1:])}


def test_hello_reports_the_firmware_and_its_capabilities(board):
    link, _proc = board
    ack = link.ask(sp.Hello(protocol_version=1, watchdog_ms=80), sp.HelloAck)
    assert ack.firmware == "vgc-board-sim 1" and ack.protocol_version == 1 and ack.motors == 6
    assert ack.capabilities == sp.CAP_VOLTAGE | sp.CAP_SETPOINT | sp.CAP_HOMING
    assert not ack.capabilities & sp.CAP_TRACKER  # the simulated board has no tracker
    assert ack.watchdog_ms == 80 and ack.counts_per_m == 1_000_000
    assert ack.voltage_limit_v == 24.0 and np.allclose(ack.rod_zero_m, REST, atol=1e-7)
    t = link.ask(sp.SetVoltages(volts=(0.0,) * 6), sp.Telemetry)
    assert not t.status & sp.ST_TRACKER_VALID and not t.status & sp.ST_HOMED
    assert t.tip_m == (0.0, 0.0, 0.0)
    fault = link.ask(sp.Hello(protocol_version=9, watchdog_ms=80), sp.Fault)
    assert fault.code == sp.FaultCode.OTHER and fault.text == "protocol version 9 not supported"


def test_options_change_what_the_board_announces():
    args = ("--setpoint-kp", "0", "--no-homing", "--voltage-limit", "12", "--firmware", "bench 7")
    with board_process(*args) as (address, _proc):
        link = Link(address)
        try:
            ack = link.ask(sp.Hello(protocol_version=1, watchdog_ms=50), sp.HelloAck)
            assert ack.capabilities == sp.CAP_VOLTAGE and ack.firmware == "bench 7"
            assert ack.voltage_limit_v == 12.0
            t = link.ask(sp.SetVoltages(volts=(0.0,) * 6), sp.Telemetry)
            assert t.status & sp.ST_HOMED  # no homing: homed from power-up
            # No CAP_SETPOINT: a setpoint latches Fault(OTHER), then the Telemetry answer.
            link.send(sp.SetRodSetpoints(lengths_m=REST))
            fault = link.wait_for(sp.Fault, 1.0)
            t = link.wait_for(sp.Telemetry, 1.0)
            assert fault.code == sp.FaultCode.OTHER and "not supported" in fault.text
            assert t.status & sp.ST_FAULT and not t.status & sp.ST_OUTPUTS_ON
        finally:
            link.port.close()


def test_the_host_backend_connects_to_the_board():
    """vgc_core's SerialRobot shakes hands as for a trial: Hello checked, faults cleared,
    Home, and the arm estimated straight from the six rest lengths. (The board has no
    tracker: the host takes the tip from elsewhere, where its backend can.)"""
    import inspect

    from vgc_core.backends.serial_robot import SerialRobot

    options = {"tracker": "none"} if "tracker" in inspect.signature(SerialRobot).parameters else {}
    with board_process("--seed", "3") as (address, _proc):
        robot = SerialRobot(address, watchdog_ms=200, **options)
        try:
            hello = robot.connect()
            state = robot.describe()["state"]
        finally:
            robot.close()
    assert hello.firmware == "vgc-board-sim 1" and not hello.capabilities & sp.CAP_TRACKER
    assert isinstance(state, dict) and state["homed"] and not state["fault_latched"]
    assert not state["tracker_valid"]
    assert np.allclose(robot.state[:4], 0.0, atol=1e-6)


def test_voltages_move_the_encoders_in_the_commanded_direction(board):
    link, _proc = board
    link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
    link.ask(sp.Home(), sp.Ack)
    start = link.ask(sp.SetVoltages(volts=(0.0,) * 6), sp.Telemetry)
    assert start.counts == (0,) * 6 and start.status & sp.ST_HOMED
    volts = (2.0, -2.0, 1.0, -1.0, 0.0, 4.0)
    t = link.drive(volts, 0.3)
    assert t.status & sp.ST_OUTPUTS_ON and not t.status & sp.ST_FAULT
    counts = np.array(t.counts)
    assert np.all(np.sign(counts) == np.sign(volts)), counts  # positive volts lengthen
    assert counts[4] == 0
    # One plant for all six rods: counts in proportion to the volts (5 mm/s per V).
    assert np.allclose(counts[[0, 1, 2, 3]] / counts[5], np.array(volts)[[0, 1, 2, 3]] / 4.0,
                       atol=0.02)  # fmt: skip
    assert 0.5 * 5e-3 * 4.0 * 0.3 < counts[5] / 1e6 < 1.5 * 5e-3 * 4.0 * 0.3
    assert t.ack_seq == link.seq - 1  # the answer to the last command, applied


def test_the_voltage_limit_clamps_what_the_rods_get():
    with board_process("--voltage-limit", "3") as (address, _proc):
        link = Link(address)
        try:
            link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
            link.ask(sp.Home(), sp.Ack)
            t = link.drive((3.0, 100.0, -3.0, -1000.0, 1.5, 0.0), 0.25)
        finally:
            link.port.close()
    c = t.counts
    assert abs(c[0] - c[1]) <= 2 and abs(c[2] - c[3]) <= 2 and c[0] == -c[2]
    assert abs(c[4] - c[0] / 2) <= 0.02 * c[0]


def test_the_watchdog_zeroes_the_outputs_and_reports_the_fault(board):
    link, _proc = board
    link.ask(sp.Hello(protocol_version=1, watchdog_ms=50), sp.HelloAck)
    link.ask(sp.Home(), sp.Ack)
    # Heartbeats well inside the timeout keep the outputs on.
    t = link.ask(sp.SetVoltages(volts=(2.0,) * 6), sp.Telemetry)
    for _ in range(15):
        time.sleep(0.01)
        link.ask(sp.Heartbeat(), sp.Ack)
    t = link.ask(sp.SetVoltages(volts=(2.0,) * 6), sp.Telemetry)
    assert t.status & sp.ST_OUTPUTS_ON and not t.status & sp.ST_FAULT
    sent = time.monotonic()
    link.send(sp.SetVoltages(volts=(2.0,) * 6))
    fault = link.wait_for(sp.Fault, 2.0, "once the host fell silent")
    silent = time.monotonic() - sent
    assert fault.code == sp.FaultCode.WATCHDOG and fault.text.startswith("no command for 50 ms")
    assert 0.050 <= silent <= 0.250, silent  # never before the timeout
    # Latched: answered, not applied, outputs off; the rods coast to a stop (20 ms lag).
    time.sleep(0.2)
    first = link.ask(sp.SetVoltages(volts=(3.0,) * 6), sp.Telemetry)
    time.sleep(0.1)
    later = link.ask(sp.SetVoltages(volts=(3.0,) * 6), sp.Telemetry)
    for telemetry in (first, later):
        assert telemetry.status & sp.ST_FAULT and telemetry.status & sp.ST_WATCHDOG
        assert not telemetry.status & sp.ST_OUTPUTS_ON
        assert telemetry.ack_seq != link.seq - 1  # not applied
    assert np.abs(np.array(later.counts) - first.counts).max() <= 1
    # ClearFault unlatches; the outputs stay off until the next SetVoltages.
    link.ask(sp.ClearFault(), sp.Ack)
    t = link.ask(sp.SetVoltages(volts=(1.0,) * 6), sp.Telemetry)
    assert not t.status & (sp.ST_FAULT | sp.ST_WATCHDOG) and t.status & sp.ST_OUTPUTS_ON
    assert t.ack_seq == link.seq - 1


def test_a_corrupted_frame_is_ignored_and_counted_and_the_next_answered(board):
    link, proc = board
    link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
    before = counters(proc)
    frame = bytearray(sp.encode_frame(sp.SetVoltages(volts=(1.0,) * 6), link.seq))
    frame[6] ^= 0x10  # one bit of a voltage: the CRC no longer matches
    link.write(bytes(frame))
    assert link.read(0.1) == []  # a board never answers an invalid frame
    seq = link.seq + 1  # the corrupted frame used one number: a gap the board may count
    link.seq = seq
    ack = link.ask(sp.Heartbeat(), sp.Ack)
    assert ack.acked_seq == seq and ack.acked_type == sp.TYPE_HEARTBEAT
    after = counters(proc)
    assert after["crc_errors"] == before["crc_errors"] + 1
    assert after["frames_ok"] == before["frames_ok"] + 1  # the Heartbeat
    assert after["bytes_discarded"] == before["bytes_discarded"] + len(frame)
    # Noise without a delimiter merges with the next frame (lost); the one after decodes.
    link.write(bytes(random.Random(5).randrange(1, 256) for _ in range(40)))
    link.send(sp.Heartbeat())
    assert link.read(0.1) == []
    t = link.ask(sp.SetVoltages(volts=(0.0,) * 6), sp.Telemetry)
    assert t.ack_seq == link.seq - 1 and not t.status & sp.ST_FAULT
    assert counters(proc)["framing_errors"] + counters(proc)["crc_errors"] == (
        after["framing_errors"] + after["crc_errors"] + 1
    )


def test_a_burst_of_bad_frames_latches_a_fault():
    with board_process("--bad-frames", "3") as (address, _proc):
        link = Link(address)
        try:
            link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
            link.write(b"\x02\x01\x00" * 3)  # three frames too short to be valid
            fault = link.wait_for(sp.Fault, 1.0)
            assert fault.code == sp.FaultCode.BAD_FRAMES
            t = link.ask(sp.SetVoltages(volts=(1.0,) * 6), sp.Telemetry)
            assert t.status & sp.ST_FAULT and not t.status & sp.ST_WATCHDOG
        finally:
            link.port.close()


def test_rod_setpoints_are_servoed_by_the_board(board):
    link, _proc = board
    link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
    target = (REST[0] + 0.001, REST[1], REST[2] - 0.0005, REST[3], REST[4], REST[5] + 0.002)
    # Not homed yet: NOT_HOMED, and the answer still comes.
    link.send(sp.SetRodSetpoints(lengths_m=target))
    assert link.wait_for(sp.Fault, 1.0).code == sp.FaultCode.NOT_HOMED
    assert link.wait_for(sp.Telemetry, 1.0).status & sp.ST_FAULT
    link.ask(sp.ClearFault(), sp.Ack)
    link.ask(sp.Home(), sp.Ack)
    end = time.monotonic() + 0.8
    while time.monotonic() < end:
        t = link.ask(sp.SetRodSetpoints(lengths_m=target), sp.Telemetry)
        time.sleep(0.005)
    want = sp.counts_for(target, 1_000_000, REST)
    assert np.abs(np.array(t.counts) - want).max() <= 20, (t.counts, want)
    assert t.status & sp.ST_OUTPUTS_ON and t.ack_seq == link.seq - 1
    # Beyond the travel (70 mm): OVER_TRAVEL, nothing moves.
    link.send(sp.SetRodSetpoints(lengths_m=(REST[0] + 0.1, *REST[1:])))
    assert link.wait_for(sp.Fault, 1.0).code == sp.FaultCode.OVER_TRAVEL


@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_board_cleanly(how):
    with board_process() as (address, proc):
        link = Link(address)
        try:
            link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
        finally:
            link.port.close()
        proc.send_signal(how)
        assert proc.wait(5) == 0
        assert proc.stderr is not None
        assert "frames_ok=1 " in proc.stderr.read()


def test_help_and_refused_options_are_in_words():
    done = subprocess.run([str(BOARD), "--help"], capture_output=True, text=True, timeout=10)
    assert done.returncode == 0 and "--watchdog-ms" in done.stdout and "--seed" in done.stdout
    for args, words in ((["--watchdog-ms", "0"], "1 .. 65535"), (["--frobnicate", "1"], "unknown"),
                        (["--rod-zero", "1,2"], "six lengths")):  # fmt: skip
        done = subprocess.run([str(BOARD), *args], capture_output=True, text=True, timeout=10)
        assert done.returncode == 2 and words in done.stderr and done.stdout == ""
