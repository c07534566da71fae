"""The virtual rig on a real pseudo-terminal, spoken to byte by byte (pyserial)."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time

import numpy as np
import pytest
import serial

from tests.serial.conftest import read_command_log, rig_process
from vgc_core import rod_lengths
from vgc_core import serial_protocol as sp
from vgc_core.backends.rig import RigFaults, VirtualRig, parse_fault


class Link:
    """The host end of the pty: send one frame, collect what comes back."""

    def __init__(self, address: str) -> None:
        self.port = serial.serial_for_url(address, baudrate=1_000_000, timeout=0)
        self.decoder = sp.FrameDecoder()
        self.seq = 0

    def send(self, message: sp.Message) -> int:
        seq = self.seq
        self.port.write(sp.encode_frame(message, seq))
        self.seq += 1
        return seq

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
        while time.monotonic() < end:
            for m in self.read(0.002):
                if isinstance(m, kind):
                    return m
        raise AssertionError(f"no {kind.__name__} {after} within {seconds:g} s")

    def ask(self, message: sp.Message, kind: type, seconds: float = 1.0):
        self.send(message)
        return self.wait_for(kind, seconds, f"answer to {message}")


@pytest.fixture
def rig():
    r = VirtualRig(seed=1)
    address = r.open_pty()
    r.start()
    link = Link(address)
    yield r, link
    link.port.close()
    r.stop()


def test_handshake_reports_the_board_and_a_wrong_version_latches_a_fault(rig):
    r, link = rig
    ack = link.ask(sp.Hello(protocol_version=1, watchdog_ms=80), sp.HelloAck)
    assert ack.protocol_version == 1 and ack.motors == 6 and ack.watchdog_ms == 80
    assert ack.capabilities & sp.CAP_VOLTAGE and ack.capabilities & sp.CAP_HOMING
    assert np.allclose(ack.rod_zero_m, rod_lengths(r.geometry, np.zeros(4)), atol=1e-6)
    fault = link.ask(sp.Hello(protocol_version=9, watchdog_ms=80), sp.Fault)
    assert fault.code == sp.FaultCode.OTHER and "version 9" in fault.text


def test_the_watchdog_zeroes_the_outputs_and_latches_until_cleared(rig):
    r, link = rig
    link.ask(sp.Hello(protocol_version=1, watchdog_ms=50), sp.HelloAck)
    link.ask(sp.Home(), sp.Ack)
    t = link.ask(sp.SetVoltages(volts=(2.0,) * 6), sp.Telemetry)
    assert t.status & sp.ST_OUTPUTS_ON and np.allclose(r.outputs, 2.0)
    last_command = r.board.last_command
    fault = link.wait_for(sp.Fault, 2.0, "once the host fell silent")
    assert fault.code == sp.FaultCode.WATCHDOG
    tripped_at = next(t for t, what in r.events if "WATCHDOG" in what)
    assert 0.045 <= tripped_at - last_command <= 0.065  # within the 50 ms watchdog
    assert np.all(r.outputs == 0)
    # Latched: commands are answered but ignored until ClearFault.
    t = link.ask(sp.SetVoltages(volts=(3.0,) * 6), sp.Telemetry)
    assert t.status & sp.ST_FAULT and t.status & sp.ST_WATCHDOG and np.all(r.outputs == 0)
    link.ask(sp.ClearFault(), sp.Ack)
    t = link.ask(sp.SetVoltages(volts=(3.0,) * 6), sp.Telemetry)
    assert not t.status & sp.ST_FAULT and np.allclose(r.outputs, 3.0)


def test_encoders_count_rod_lengths_and_the_tracker_samples_at_its_rate(rig):
    r, link = rig
    ack = link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
    link.ask(sp.Home(), sp.Ack)
    volts = (1.5, -1.5, 0.5, 0.0, 1.0, -1.0)
    stamps, end = set(), time.monotonic() + 30
    while len(stamps) < 50 and time.monotonic() < end:  # constant volts: the arm bends
        t = link.ask(sp.SetVoltages(volts=volts), sp.Telemetry)
        stamps.add(t.tip_time_us)
        time.sleep(0.001)
    # ~80 Hz, on the tracker's own clock: never faster, and a host asking every ms sees
    # most samples (however late this thread ran).
    gaps = np.diff(sorted(stamps)) / 1e6
    assert len(stamps) == 50 and gaps.min() >= 0.99 / 80 and np.median(gaps) <= 2 / 80, gaps
    t = link.ask(sp.SetVoltages(volts=volts), sp.Telemetry)
    measured = np.array(sp.rod_lengths(t.counts, ack.counts_per_m, ack.rod_zero_m))
    assert np.abs(measured - np.array(ack.rod_zero_m)).max() > 1e-4  # the rods moved
    assert all(isinstance(c, int) for c in t.counts)
    # Quantisation: the counts are the rod lengths rounded to 1 um (checked on the rig's
    # own state, which keeps moving between a reply and a look from here).
    r.stop()
    truth = rod_lengths(r.geometry, r.sim.state[:4])
    counted = np.array(sp.rod_lengths(r.counts(), ack.counts_per_m, ack.rod_zero_m))
    # HelloAck carries rod_zero_m as float32: its rounding (~3e-8 m here) adds to the
    # half count (seen: 5.0024e-7 m against a bound of exactly 0.5e-6).
    f32 = np.abs(np.asarray(ack.rod_zero_m) - np.asarray(r.rod_zero_m))
    assert np.abs(counted - truth).max() <= 0.5e-6 + f32.max() + 1e-12


def test_noise_on_the_line_never_stops_the_rig(rig):
    r, link = rig
    rng = random.Random(3)
    for _ in range(200):
        link.port.write(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
    link.port.write(b"\x00")
    ack = link.ask(sp.Hello(protocol_version=1, watchdog_ms=50), sp.HelloAck)
    assert ack.motors == 6
    assert r._thread.is_alive() and r._decoder.framing_errors + r._decoder.crc_errors > 0


def test_fault_options_parse_or_say_what_is_allowed():
    f = RigFaults()
    for text in ("drop=0.1", "corrupt=0.05", "delay=30", "stall=2", "vanish=1.5",
                 "tracker-dropout=1:0.5", "board-fault=2"):  # fmt: skip
        parse_fault(text, f)
    assert f.drop == 0.1 and f.tracker_dropout == (1.0, 0.5) and f.board_fault_at == 2.0
    for bad in ("drop=2", "explode=1", "stall=soon"):
        with pytest.raises(ValueError, match="is not allowed: expected one of"):
            parse_fault(bad, f)


def test_mutated_valid_frames_never_stop_the_rig_or_get_applied(rig):
    """Valid command frames with bytes flipped, cut or spliced: the rig rejects every
    damaged one (its CRC), keeps serving, and never applies a damaged motion command."""
    r, link = rig
    link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
    link.ask(sp.Home(), sp.Ack)
    rng = random.Random(11)
    good = sp.encode_frame(sp.SetVoltages(volts=(0.5,) * 6), 99)
    applied_before = r.commands_applied
    sent = 0
    for _ in range(300):
        frame = bytearray(good[:-1])  # without its delimiter
        kind = rng.randrange(3)
        if kind == 0:
            frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
        elif kind == 1:
            del frame[rng.randrange(1, len(frame)) :]
        else:
            frame[rng.randrange(len(frame))] = rng.randrange(1, 256)
        if bytes(frame) == good[:-1]:
            continue  # a "mutation" that changed nothing is still a valid frame
        sent += 1
        link.port.write(bytes(frame) + b"\x00")
    link.ask(sp.Heartbeat(), sp.Ack)  # answered in order: every damaged frame was handled
    assert r._thread.is_alive()
    assert r.commands_applied == applied_before  # nothing damaged was applied
    # every damaged frame counted (a flip that makes a 0x00 splits one frame into two)
    assert r._decoder.crc_errors + r._decoder.framing_errors >= sent > 250
    t = link.ask(sp.SetVoltages(volts=(0.25,) * 6), sp.Telemetry)
    assert np.allclose(r.outputs, 0.25) and not t.status & sp.ST_FAULT


def test_with_a_two_mass_drive_the_encoders_read_the_motor_side():
    from vgc_core import TwoMassDrive
    from vgc_core.backends.simulator import Simulator

    r = VirtualRig(Simulator(plant=TwoMassDrive()), seed=1)
    r.sim.reset(np.array([0.0, -0.2, 0.0, 0.3]))  # bent: the springs carry rod forces
    motor_side = r.sim.state[8:14]
    arm_side = rod_lengths(r.geometry, r.sim.state[:4])
    counted = (np.array(r._raw_counts()) / r.counts_per_m) + r.rod_zero_m
    assert np.abs(counted - motor_side).max() <= 0.5e-6 + 1e-12  # y, to one count
    assert np.abs(motor_side - arm_side).max() > 2e-6  # and y is not l(psi)
    # The direct drive has no motor side: its encoders read l(psi) as before.
    d = VirtualRig(seed=1)
    d.sim.reset(np.array([0.0, -0.2, 0.0, 0.3]))
    direct = (np.array(d._raw_counts()) / d.counts_per_m) + d.rod_zero_m
    assert np.abs(direct - rod_lengths(d.geometry, d.sim.state[:4])).max() <= 0.5e-6 + 1e-12


def test_vgc_rig_loads_its_compiled_code_before_it_prints_its_address():
    """A host may send Hello the moment the address appears; loading (or, with an empty
    cache, compiling for a minute) after that left the Hello unanswered. Numba reports
    each cache load and save (NUMBA_DEBUG_CACHE): none may follow the address, however
    the rig is then used."""
    env = {**os.environ, "NUMBA_DEBUG_CACHE": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "vgc_cli", "rig"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, env=env)  # fmt: skip
    try:
        lines = []
        while not (lines and lines[-1].startswith("/dev/")):  # the cache reports, the address
            line = proc.stdout.readline()
            assert line, f"vgc rig ended without an address: {lines[-5:]}"
            lines.append(line.strip())
        link = Link(lines[-1])
        ack = link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck, 0.25)
        link.ask(sp.Home(), sp.Ack)
        first = link.ask(sp.SetVoltages(volts=(0.5,) * 6), sp.Telemetry)
        t = first
        while t.board_time_us - first.board_time_us < 100_000:  # 0.1 s of the arm moving
            t = link.ask(sp.SetVoltages(volts=(0.5,) * 6), sp.Telemetry)
        link.port.close()
    finally:
        proc.terminate()
        rest, _ = proc.communicate(timeout=30)
    after = [line for line in rest.splitlines() if line.startswith("[cache]")]
    assert ack.motors == 6 and t.status & sp.ST_OUTPUTS_ON
    assert after == [], after[:4]


def test_the_command_log_has_every_command_as_received(tmp_path):
    log = tmp_path / "commands.jsonl"
    r = VirtualRig(seed=1, voltage_limit_v=2.0, command_log=log)
    address = r.open_pty()
    r.start()
    link = Link(address)
    try:
        ack = link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
        assert ack.voltage_limit_v == 2.0  # announced
        link.ask(sp.SetVoltages(volts=(3.0, -0.5, 0.0, 0.0, 0.0, 0.0)), sp.Telemetry)
        assert np.allclose(r.outputs, (2.0, -0.5, 0, 0, 0, 0))  # clamped to its limit
        link.ask(sp.Heartbeat(), sp.Ack)
        before = time.monotonic()
        link.ask(sp.SetVoltages(volts=(1.0,) * 6), sp.Telemetry)
    finally:
        link.port.close()
        r.stop()
    entries = read_command_log(log)
    assert [(e["seq"], e["type"]) for e in entries] == [
        (0, "Hello"), (1, "SetVoltages"), (2, "Heartbeat"), (3, "SetVoltages")
    ]  # fmt: skip
    assert entries[1]["volts"] == [3.0, -0.5, 0.0, 0.0, 0.0, 0.0]  # as sent, not clamped
    assert entries[1]["applied"] and entries[3]["applied"]
    assert entries[0]["t"] <= entries[1]["t"] <= entries[2]["t"] <= before <= entries[3]["t"]


def test_a_latched_fault_shows_in_the_command_log_as_not_applied(tmp_path):
    log = tmp_path / "commands.jsonl"
    r = VirtualRig(seed=1, command_log=log)
    address = r.open_pty()
    r.start()
    link = Link(address)
    try:
        link.ask(sp.Hello(protocol_version=1, watchdog_ms=1000), sp.HelloAck)
        link.ask(sp.SetRodSetpoints(lengths_m=(0.9,) * 6), sp.Telemetry)  # latches OTHER
        link.ask(sp.SetVoltages(volts=(1.0,) * 6), sp.Telemetry)
    finally:
        link.port.close()
        r.stop()
    last = read_command_log(log)[-1]
    assert last["type"] == "SetVoltages" and last["applied"] is False


@pytest.mark.parametrize("option,value,message", [
    ("--voltage-limit", "0", "--voltage-limit 0.0 is not allowed: above 0 and at most 1000 V"),
    ("--voltage-limit", "nan", "--voltage-limit nan is not allowed"),
    ("--log-commands", "/nonexistent/commands.jsonl",
     "--log-commands /nonexistent/commands.jsonl: cannot write it"),
], ids=["zero-voltage", "nan-voltage", "unwritable-log"])  # fmt: skip
def test_rig_options_are_refused_in_words(option, value, message):
    proc = subprocess.run([sys.executable, "-m", "vgc_cli", "rig", option, value],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert proc.stdout == ""  # no address: nothing to connect to


@pytest.mark.skipif(os.geteuid() != 0, reason="raising a priority needs root or CAP_SYS_NICE")
def test_vgc_rig_runs_above_ordinary_work():
    """The virtual board must not be starved by the host's load (a real one has its own
    processor): nice -5 when permitted, below the control loop's priority."""
    from vgc_cli.rig import RIG_NICE

    with rig_process() as (_address, proc), open(f"/proc/{proc.pid}/stat") as f:
        nice = int(f.read().rsplit(")", 1)[1].split()[16])
    assert nice == RIG_NICE == -5
