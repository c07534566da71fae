"""Whole trials against the C firmware (issue 17's acceptance): the real `vgc run
--backend serial` CLI in a subprocess, driving the real vgc-board on its pty, with
``--tracker none`` (vgc-board has no tip tracker: the tip is estimated from the encoders,
so the servo error is the rods', ``--error-source encoder``; task-space error is refused,
tests/serial/test_trackers.py).

vgc-board's plant is six independent rods, not the arm (firmware/README.md): the trial's
tip errors say nothing about tracking, only that the loop ran."""

from __future__ import annotations

import json
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.firmware.conftest import board_process
from tests.serial.conftest import RELAXED
from vgc_core import CirclePath, Geometry
from vgc_core.backends.serial_robot import SerialLimits
from vgc_core.planning import plan_trial
from vgc_core.recording import TOPIC_STATE, Recording

# vgc run compiles (or loads) its kernels at start-up: fill the cache first, as tests/serial.
pytestmark = pytest.mark.usefixtures("firmware_built", "compiled_kernels")

TRIAL = ["--tracker", "none", "--error-source", "encoder", "--path", "circle",
         "--controller", "vg", "--rate", "1000", *RELAXED]  # fmt: skip
"""A 1 kHz circle without a tracker; the relaxed watchdog and silence limits of
tests/serial (a 2-core machine running the suite, the board and the host at once)."""


def vgc_run_args(address: str, folder: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "vgc_cli", "run", "--backend", "serial", "--serial-port",
            address, "--recordings", str(folder), "--json", *TRIAL, *extra]  # fmt: skip


def last_json(stdout: str) -> dict:
    lines = stdout.strip().splitlines()
    return json.loads(lines[-1]) if lines else {}


def states(recording: str) -> tuple[Recording, dict, list[dict]]:
    with Recording.open(recording) as rec:
        plant = json.loads(rec.metadata["plant"])
        samples = [m for _t, m in rec.messages(TOPIC_STATE)]
    return rec, plant, samples


def approach_steps() -> int:
    """How many commands the host sends before the circle's first step: SerialRobot moves
    the arm from straight to the plan's start at ``approach_speed_rad_s`` (at least 1 s),
    then holds it 0.5 s, at the trial's rate (1 kHz)."""
    start = plan_trial(Geometry(), CirclePath(), 1000.0, 3.0).start_config
    move_s = max(1.0, float(np.max(np.abs(start))) / SerialLimits().approach_speed_rad_s)
    return int(np.ceil(move_s * 1000)) + 500


def commands_answered(board: subprocess.Popen) -> int:
    """The board's ``commands=`` counter, asked for with SIGUSR1 (printed on stderr)."""
    assert board.stderr is not None
    board.send_signal(signal.SIGUSR1)
    ready, _, _ = select.select([board.stderr], [], [], 2.0)
    if not ready:
        raise RuntimeError("vgc-board did not print its counters on SIGUSR1")
    line = board.stderr.readline()
    found = re.search(r"\bcommands=(\d+)", line)
    assert found, line
    return int(found.group(1))


def test_a_3_s_circle_at_1_khz_runs_against_the_firmware_and_is_recorded(tmp_path):
    with board_process() as (address, _board):
        done = subprocess.run(vgc_run_args(address, tmp_path, "--duration", "3"),
                              capture_output=True, text=True, timeout=90)  # fmt: skip
    result = last_json(done.stdout)
    assert done.returncode == 0 and result["status"] == "completed", (result, done.stderr)
    assert result["backend"] == "serial" and result["steps"] == 3000
    rec, plant, samples = states(result["recording"])
    assert rec.metadata["backend"] == "serial" and rec.status == "completed"
    assert plant["port"] == address
    assert plant["tip_source"] == "estimated" and plant["tracker"]["kind"] == "none"
    assert len(samples) == 3000


def test_killing_the_board_mid_trial_aborts_with_a_reason_and_keeps_the_recording(tmp_path):
    with board_process() as (address, board):
        args = vgc_run_args(address, tmp_path, "--duration", "6")
        host = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            # Mid-trial: the board has answered the approach to the start and then a
            # second's worth of the circle's commands. Start-up (kernels, the handshake)
            # takes seconds before the first.
            kill_at, deadline = approach_steps() + 1000, time.monotonic() + 60
            while commands_answered(board) < kill_at:
                assert host.poll() is None, host.communicate()
                assert time.monotonic() < deadline, "the trial did not start"
                time.sleep(0.1)
            board.send_signal(signal.SIGKILL)
            board.wait(10)
            out, err = host.communicate(timeout=60)
        finally:
            if host.poll() is None:
                host.kill()
                host.communicate()
    result = last_json(out)
    assert host.returncode == 1 and result["status"] == "aborted", (result, err)
    # The pty's other end closed: the next read on it fails ("vanished: device reports
    # readiness to read but returned no data"), or the next write (EIO).
    assert re.search(rf"the serial port {re.escape(address)} (vanished|failed on write)",
                     result["reason"]), result["reason"]  # fmt: skip
    assert 500 <= result["steps"] < 6000
    rec, _plant, samples = states(result["recording"])
    assert rec.status == "aborted" and rec.end is not None
    assert len(samples) == result["steps"]  # every step up to the kill is kept
