"""What reaches the board when a trial is stopped, aborted or zeroed, and under which
voltage limit: the host (SerialRobot in this process) against `vgc rig` in its own
process on a real pty, checked on the rig's log of every command it received."""

from __future__ import annotations

import dataclasses
import os
import re
import threading
import time
import tty
from pathlib import Path

import numpy as np
import pytest

from tests.serial.conftest import read_command_log, rig_process
from tests.waiting import wait_until
from vgc_core import (
    BackendFault,
    CirclePath,
    Controller,
    ControlLoop,
    InvalidParameter,
    ServoSettings,
    TrialResult,
    plan_trial,
)
from vgc_core import serial_protocol as sp
from vgc_core.backends.base import SampleBlock
from vgc_core.backends.rig import VirtualRig
from vgc_core.backends.serial_robot import SerialLimits, SerialRobot
from vgc_core.controllers import ServoState
from vgc_core.defaults import paper_gains

pytestmark = pytest.mark.usefixtures("compiled_kernels")

# As RELAXED in conftest: this busy machine makes the default 20 ms silence and 0.5 m/s
# rod speed fault on a late step, which is not what these tests are about.
LIMITS = SerialLimits(reply_timeout_s=0.15, rod_speed_m_s=3.0)
WATCHDOG_MS = 400
LOOSE_M = 1.0
"""The loop's tracking-error limit here (0.2 m by default): when other work starves this
process, late steps let the arm swing hundreds of mm off the path (seen: blocks 31 ms
late at the median) and the default limit would end the trial before what is tested
happens. The host's rod travel and rod speed limits still stop a runaway."""
PROMPT_S = 0.25
"""The zero must reach the board this soon after it was asked for: well before the
board's own watchdog (400 ms here) would have zeroed the outputs instead."""


def _robot(address: str, **limits: float) -> SerialRobot:
    return SerialRobot(address, limits=dataclasses.replace(LIMITS, **limits),
                       watchdog_ms=WATCHDOG_MS)  # fmt: skip


def _start(loop: ControlLoop) -> tuple[threading.Thread, list[TrialResult]]:
    results: list[TrialResult] = []
    thread = threading.Thread(target=lambda: results.append(loop.run()), daemon=True)
    thread.start()
    return thread, results


def _everything_sent(log: Path, robot: SerialRobot) -> list[dict]:
    """The rig's log once it holds every frame the host wrote (the rig handles each a
    moment after the host wrote it)."""
    last_seq = (robot._seq - 1) & 0xFFFF

    def complete() -> list[dict]:
        entries = read_command_log(log)
        return entries if entries and entries[-1]["seq"] == last_seq else []

    return wait_until(complete, 10, f"the rig logging the host's last frame (seq {last_seq})")


def _moves(entry: dict) -> bool:
    return entry["type"] == "SetRodSetpoints" or any(entry.get("volts", ()))


def _is_zero(entry: dict) -> bool:
    return entry["type"] == "SetVoltages" and not _moves(entry)


def _assert_nothing_after_the_zeroing(entries: list[dict]) -> dict:
    """After the first zero SetVoltages that follows motion, the board got nothing but
    zero SetVoltages. Returns that first zero."""
    first_move = next((i for i, e in enumerate(entries) if _moves(e)), None)
    assert first_move is not None, "the trial never commanded a voltage"
    zeros = (i for i in range(first_move, len(entries)) if _is_zero(entries[i]))
    zero = next(zeros, None)
    assert zero is not None, "the board never got a zero command after the motion"
    later = [e for e in entries[zero:] if not _is_zero(e)]
    assert later == [], f"after the zeroing the board still got {later[:3]}"
    return entries[zero]


ACTIONS = {
    "stop": lambda loop, robot: loop.stop(),
    "abort": lambda loop, robot: loop.abort("emergency stop"),
    "zero_outputs": lambda loop, robot: robot.zero_outputs(),  # the server's e-stop does this
}
EXPECTED = {
    "stop": ("stopped", "stopped on request"),
    "abort": ("aborted", "emergency stop"),
    "zero_outputs": ("aborted", "the outputs were zeroed"),
}


@pytest.mark.parametrize("how", list(ACTIONS))
def test_after_a_stop_an_abort_or_a_zeroing_the_rig_gets_no_voltage(tmp_path, how):
    """From another thread, mid-trial: the board gets its zero at once and then nothing;
    the host refuses any further motion command (BackendFault), not just the loop."""
    log = tmp_path / "commands.jsonl"
    with rig_process("--log-commands", str(log)) as (address, _rig):
        robot = _robot(address)
        plan = plan_trial(robot.geometry, CirclePath(), 1000.0, 4.0)
        loop = ControlLoop(robot, Controller(paper_gains("circle", "pid")), plan, realtime=True,
                           max_error_m=LOOSE_M)  # fmt: skip
        thread, results = _start(loop)
        wait_until(lambda: loop.steps_done >= 300 or not thread.is_alive(), 120,
                   "the trial running for 0.3 s")  # fmt: skip
        asked = time.monotonic()  # the rig's log uses this clock too (one per machine)
        ACTIONS[how](loop, robot)
        thread.join(30)
        entries = _everything_sent(log, robot)
        with pytest.raises(BackendFault, match="outputs were zeroed"):
            robot.run_block(loop.controller, ServoState(), plan, SampleBlock.empty(0, 1))
        assert len(_everything_sent(log, robot)) == len(entries)  # and it wrote nothing
    result = results[0]
    status, reason = EXPECTED[how]
    assert result.status == status and reason in result.reason, result
    assert 300 <= result.steps < plan.steps
    zero = _assert_nothing_after_the_zeroing(entries)
    assert asked <= zero["t"] <= asked + PROMPT_S, (zero["t"] - asked, zero)


def test_the_rod_speed_limit_trips_at_its_value_not_beyond(tmp_path):
    """A rod faster than ``rod_speed_m_s`` stops the trial at the first sample over it.
    With a limit of 3 mm/s, well below what the move to the start needs (the encoder
    counts alone make 1-4 mm/s steps), the speed reported is that limit's, not a
    multiple of it (a ten times looser limit would report 30 mm/s or never trip). The
    speed is measured over the board's own clock, so a late host does not change it."""
    limit = 0.003
    with rig_process() as (address, _rig):
        robot = _robot(address, rod_speed_m_s=limit)
        plan = plan_trial(robot.geometry, CirclePath(), 1000.0, 4.0)
        loop = ControlLoop(robot, Controller(paper_gains("circle", "pid")), plan, realtime=True,
                           max_error_m=LOOSE_M)  # fmt: skip
        result = loop.run()
    assert result.status == "aborted", result
    found = re.search(r"a rod moved at ([0-9.e-]+) m/s \(limit ([0-9.e-]+) m/s\)", result.reason)
    assert found, result.reason
    assert float(found.group(2)) == limit
    # >=: a speed just over the limit prints as the limit at four significant digits
    assert limit <= float(found.group(1)) <= 3 * limit, result.reason


def test_an_emergency_stop_during_the_handshake_ends_it_before_anything_moves(tmp_path):
    """The e-stop comes while the host loads its compiled code at the start of the
    handshake (seconds with a cold cache): the handshake must not carry on and move
    the arm to the trial's start."""
    log = tmp_path / "commands.jsonl"
    with rig_process("--log-commands", str(log)) as (address, _rig):
        robot = _robot(address)
        plan = plan_trial(robot.geometry, CirclePath(), 1000.0, 2.0)
        loop = ControlLoop(robot, Controller(paper_gains("circle", "pid")), plan, realtime=True,
                           max_error_m=LOOSE_M)  # fmt: skip
        warm_up = robot.warm_up

        def warm_up_then_emergency_stop() -> None:
            warm_up()
            button = threading.Thread(target=loop.abort, args=("emergency stop",))
            button.start()
            button.join()

        robot.warm_up = warm_up_then_emergency_stop  # type: ignore[method-assign]
        result = loop.run()
        entries = _everything_sent(log, robot) if robot._seq else []
    assert result.status == "aborted" and result.reason == "emergency stop" and result.steps == 0
    assert [e for e in entries if not _is_zero(e)] == [], entries


@pytest.mark.parametrize("lowest", ["board", "host", "controller"])
def test_no_voltage_above_the_lowest_limit_reaches_the_rig(tmp_path, lowest):
    """The host sends min(its own limit, the limit the board announced in HelloAck, the
    controller's), and records what it sent. The host's and the board's limits hold
    from the first command; the controller's from the trial's first step (the approach
    to the start runs the host's own servo: prepare() is not given the controller)."""
    low = 0.02  # V: the circle asks for up to ~0.04 V on this plant (1e4 N/V)
    log = tmp_path / "commands.jsonl"
    board = ["--voltage-limit", str(low)] if lowest == "board" else []
    with rig_process("--log-commands", str(log), *board) as (address, _rig):
        robot = _robot(address, voltage_v=low if lowest == "host" else 24.0)
        settings = ServoSettings(voltage_limit_v=low if lowest == "controller" else 24.0)
        plan = plan_trial(robot.geometry, CirclePath(), 1000.0, 2.0)
        loop = ControlLoop(robot, Controller(paper_gains("circle", "pid"), settings), plan,
                           realtime=True, max_error_m=LOOSE_M)  # fmt: skip
        blocks: list[SampleBlock] = []
        loop.subscribe(blocks.append)
        trial_seq = _note_the_trials_first_seq(robot)
        result = loop.run()
        entries = _everything_sent(log, robot)
    assert trial_seq, result.reason  # the trial itself ran
    first = 0 if lowest != "controller" else trial_seq[0]
    limit = float(np.float32(low))  # the nearest f32, as on the wire (just below 0.02)
    sent = np.abs([e["volts"] for e in entries if e["type"] == "SetVoltages" and e["seq"] >= first])
    assert sent.max() <= limit, (sent.max(), result.reason)
    assert sent.max() >= 0.999 * limit  # it asked for more: the limit was at work
    assert np.abs(np.concatenate([b.voltage for b in blocks])).max() <= low  # as recorded


def _note_the_trials_first_seq(robot: SerialRobot) -> list[int]:
    """A list that gets the seq of the trial's first command (after the approach)."""
    noted: list[int] = []
    run_block = robot.run_block

    def noting(controller: Controller, servo: ServoState, plan, out: SampleBlock) -> None:
        if out.first == 0:
            noted.append(robot._seq)
        run_block(controller, servo, plan, out)

    robot.run_block = noting  # type: ignore[method-assign]
    return noted


def test_a_board_silent_to_hello_is_said_to_be_maybe_not_started():
    """The first handshake failing is what a board still booting (or a rig still
    compiling) looks like: the message says so."""
    master, slave = os.openpty()  # nobody answers on the other side
    tty.setraw(master)
    try:
        robot = SerialRobot(os.ttyname(slave))
        with pytest.raises(BackendFault) as fault:
            robot.connect()
    finally:
        os.close(master)
        os.close(slave)
    assert str(fault.value).startswith(
        "no answer from the board to Hello within 1000 ms (4 tries) (timeout): is it "
        "connected, powered and started (a virtual rig prints its address only once it "
        "answers), and is this its port?"
    )


class _RecordingPort:
    """A port that notes, for each frame written, whether the session was already over."""

    def __init__(self, robot: SerialRobot) -> None:
        self.robot = robot
        self.writes: list[tuple[sp.Message, bool]] = []

    def write(self, frame: bytes) -> int:
        self.writes.append((sp.decode_frame(frame)[1], self.robot._shut))
        return len(frame)

    def close(self) -> None:
        pass


def test_the_session_is_over_before_the_zero_command_goes_out():
    """Marked over first, under the write lock: a control step on another thread then
    either wrote its voltages before the zero, or is refused; none can slip in after."""
    robot = SerialRobot("unused")
    port = _RecordingPort(robot)
    robot._port = port
    button = threading.Thread(target=robot.zero_outputs)  # not the owner: port stays open
    button.start()
    button.join()
    assert port.writes == [(sp.SetVoltages(volts=(0.0,) * 6), True)]
    with pytest.raises(BackendFault, match="outputs were zeroed"):
        robot._send(sp.SetVoltages(volts=(1.0,) * 6))
    assert len(port.writes) == 1


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), 2000.0])
def test_a_host_voltage_limit_that_would_not_limit_is_refused(bad):
    with pytest.raises(InvalidParameter, match=r"voltage_v = .* is not allowed: expected a limit"):
        SerialLimits(voltage_v=bad)


def test_a_board_announcing_a_voltage_limit_of_zero_or_less_is_refused():
    """Like a board with a firmware bug: the limit in its HelloAck is not one to trust."""
    rig = VirtualRig(seed=1)
    rig.voltage_limit_v = -1.0  # what no --voltage-limit allows; a faulty firmware could
    robot = SerialRobot(rig.open_pty())
    rig.start()
    try:
        with pytest.raises(BackendFault, match=r"announces a voltage limit of -1 V; a board"):
            robot.connect()
        assert not robot.connected and rig.commands_applied == 0  # nothing was sent after
    finally:
        robot.close()
        rig.stop()
