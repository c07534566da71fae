"""`vgc run --backend serial` against `vgc rig` on a real pty: whole trials, recorded,
and every fault the rig can inject, each stopping the trial safely."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.serial.conftest import RELAXED, rig_process
from vgc_core import CirclePath, Controller, run_trial
from vgc_core.backends.rig import RigFaults, VirtualRig
from vgc_core.backends.serial_robot import SerialLimits, SerialRobot
from vgc_core.defaults import paper_gains
from vgc_core.recording import TOPIC_STATE, Recording

# Each test starts processes with start-up deadlines: fill the compile cache first.
pytestmark = pytest.mark.usefixtures("compiled_kernels")


def vgc_run(address: str, folder, *extra: str, timeout: float = 90) -> tuple[int, dict, str]:
    proc = subprocess.run(
        [sys.executable, "-m", "vgc_cli", "run", "--backend", "serial", "--serial-port", address,
         "--recordings", str(folder), "--json", *extra],
        capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    out = proc.stdout.strip().splitlines()
    return proc.returncode, json.loads(out[-1]) if out else {}, proc.stderr


@pytest.mark.parametrize("controller", ["pid", "vg"])
def test_the_circle_runs_on_the_virtual_rig_and_is_recorded_as_serial(tmp_path, controller):
    with rig_process() as (address, _rig):
        code, result, err = vgc_run(address, tmp_path, "--path", "circle", "--controller",
                                    controller, "--duration", "4", *RELAXED)  # fmt: skip
    assert code == 0 and result["status"] == "completed", (result, err)
    assert result["backend"] == "serial" and result["steps"] == 4000
    # It followed the 80 mm circle: on the simulator PID's RMS error is 2.9 mm; over the
    # rig it is larger (noisy 80 Hz tracker, 1 um encoders, one period of latency, and a
    # late step on a busy machine holds a voltage for several periods: VG's reached 6.06 mm
    # in one loaded clean-clone run). Following the circle, not a tracking figure: a servo
    # that does not follow it is off by tens of mm.
    assert result["rms_error_m"] < 0.010 and result["max_error_m"] < 0.04
    with Recording.open(result["recording"]) as rec:
        assert rec.metadata["backend"] == "serial" and rec.status == "completed"
        states = [m for _t, m in rec.messages(TOPIC_STATE)]
    assert len(states) == 4000
    assert json.loads(rec.metadata["plant"])["port"] == address


FAULTS = [
    ("vanish=1.0", r"vanished|not open|failed on write"),
    ("stall=1.0", r"no answer from the board"),
    ("delay=40", r"no answer from the board"),
    ("corrupt=0.4", r"corrupted frames"),
    ("drop=0.4", r"went missing|no answer"),
    ("tracker-dropout=1.0:2", r"tracker has been invalid"),
    ("board-fault=1.0", r"fault \(DRIVE\): motor drive 3 over current"),
]


@pytest.mark.parametrize("fault,reason", FAULTS, ids=[f for f, _ in FAULTS])
def test_each_injected_fault_aborts_the_trial_and_keeps_the_recording(tmp_path, fault, reason):
    strict = fault.startswith(("stall", "delay"))  # about the silence limit itself
    limits = ["--watchdog-ms", "400"] + ([] if strict else ["--reply-timeout-ms", "150"])
    with rig_process("--fault", fault) as (address, _rig):
        code, result, err = vgc_run(address, tmp_path, "--path", "circle", "--controller", "vg",
                                    "--duration", "6", *limits)  # fmt: skip
    assert code == 1 and result["status"] == "aborted", (result, err)
    assert re.search(reason, result["reason"]), result["reason"]
    if result["steps"]:  # the fault came during the trial: everything up to it is kept
        with Recording.open(result["recording"]) as rec:
            assert rec.status == "aborted" and rec.end is not None
            n = sum(1 for _ in rec.messages(TOPIC_STATE))
        assert n == result["steps"]


def test_host_side_outputs_are_zero_at_once_when_the_board_stalls():
    rig = VirtualRig(faults=RigFaults(stall_at=0.8))
    robot = SerialRobot(rig.open_pty(), limits=SerialLimits(reply_timeout_s=0.05))
    rig.start()
    try:
        result = run_trial(robot, Controller(paper_gains("circle", "pid")), CirclePath(),
                           duration_s=5.0, realtime=True)  # fmt: skip
        assert result.status == "aborted" and "no answer" in result.reason
        # The host's zero command reaches the (mute but listening) board at once.
        deadline = time.monotonic() + 0.01
        while np.any(rig.outputs != 0.0) and time.monotonic() < deadline:
            time.sleep(0.0005)
        assert np.all(rig.outputs == 0.0)
        assert not rig.board.watchdog_tripped  # zeroed by the host, not the backstop
    finally:
        rig.stop()


def test_a_wrong_port_is_a_clear_refusal_not_a_crash(tmp_path):
    code, result, err = vgc_run("/dev/nonexistent-board", tmp_path, "--path", "circle",
                                "--duration", "1")  # fmt: skip
    assert code == 1 and result["status"] == "aborted"
    assert "cannot open the serial port /dev/nonexistent-board" in result["reason"]
    code, _result, err = vgc_run("", tmp_path, "--path", "circle")
    assert code == 2 and "serial_port" in err
