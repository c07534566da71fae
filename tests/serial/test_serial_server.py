"""`vgc serve --backend serial` against `vgc rig --tcp`: trials through the API, a board
fault shown in words, and the next trial reconnecting without a server restart."""

from __future__ import annotations

import re

import pytest

from tests.serial.conftest import RELAXED, rig_process
from tests.server.conftest import start_server, stop_server, wait_status
from vgc_core.recording import Recording

# Each test starts processes with start-up deadlines: fill the compile cache first.
pytestmark = pytest.mark.usefixtures("compiled_kernels")


def test_the_server_drives_the_rig_and_recovers_from_a_board_fault(tmp_path):
    # The fault comes 2.5 s after the first motion command, well inside the 6 s trial: at
    # 1.0 s a loaded machine could take that long between the holding voltages and the
    # first step, and the fault then landed "before the first step" (seen once in CI).
    with rig_process("--tcp", "--fault", "board-fault=2.5") as (address, _rig):
        assert re.fullmatch(r"socket://127\.0\.0\.1:\d+", address)
        server = start_server(tmp_path, "--backend", "serial", "--serial-port", address,
                              *RELAXED)  # fmt: skip
        try:
            with server.client() as c:
                robot = c.get("/api/robot").json()
                assert robot["backend"] == "serial" and robot["description"]["port"] == address
                first = c.post("/api/trials", json={"path": {"kind": "circle"},
                                                    "duration_s": 6}).json()  # fmt: skip
                first = wait_status(c, first["id"], timeout=60)
                assert first["status"] == "aborted"
                assert "fault (DRIVE)" in first["result"]["reason"]  # in words, for the UI
                # The next trial shakes hands again (the fault is cleared): no restart.
                second = c.post("/api/trials", json={"path": {"kind": "circle"},
                                                     "duration_s": 2}).json()  # fmt: skip
                second = wait_status(c, second["id"], timeout=60)
                assert second["status"] == "completed", second["result"]["reason"]
                with Recording.open(server.recordings / second["recording"]) as rec:
                    assert rec.metadata["backend"] == "serial"
                board = c.get("/api/robot").json()["description"]
                assert board["board"]["firmware"] and board["state"]["homed"]  # calibration
        finally:
            stop_server(server)
