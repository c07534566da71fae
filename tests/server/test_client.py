"""server.client.Lab and examples/circle_pid_vs_vg.py against a real `vgc serve` on loopback."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from server.client import Lab, LabError
from tests.server.conftest import free_port, settle, start_server, stop_server


@pytest.fixture
def server(module_server):
    """The tests here share one server; each leaves it idle (``settle``)."""
    yield module_server
    settle(module_server)


ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "circle_pid_vs_vg.py"


def test_health_robot_and_sensitivity_through_the_client(server):
    with Lab(server.url) as lab:
        assert lab.health()["status"] == "ok"
        robot = lab.robot()
        assert robot["state"] == "idle" and robot["trial_id"] is None
        assert lab.sensitivity([0, 0, 0, 0], "z")["lambda_norm"] == 0.0
        assert lab.sensitivity([0, -0.1309, 0, 0.2618], "y")["lambda_norm"] > 0
        with pytest.raises(LabError) as bad:
            lab.sensitivity([0, 0, 0, 0], "w")
        assert bad.value.status == 422 and bad.value.code == "invalid_parameter"
        assert "direction" in bad.value.message
        stop = lab.estop()  # nothing running: the outputs are zeroed all the same
        assert stop["trial"] is None and stop["outputs_zeroed"] is True
    assert lab._http.is_closed  # the context manager closed the connection pool


def test_a_short_trial_runs_and_wait_returns_it_finished(server):
    with Lab(server.url) as lab:
        trial = lab.start_trial(duration_s=1.0)
        assert trial["status"] == "running" and trial["spec"]["path"] == "circle"
        assert lab.robot()["trial_id"] == trial["id"]
        done = lab.wait(trial["id"], timeout=30)
        assert done["status"] == "completed" and done["result"]["steps"] == 1000
        assert done["progress"] == 1.0 and lab.trial(trial["id"]) == done
        assert trial["recording"] in [r["name"] for r in lab.recordings()]
        assert (server.recordings / trial["recording"]).is_file()
        with pytest.raises(LabError) as missing:
            lab.trial("no-such-trial")
        assert missing.value.status == 404 and missing.value.code == "unknown_trial"


def test_path_options_and_gains_reach_the_server(server):
    with Lab(server.url) as lab:
        trial = lab.start_trial("circle", "pid", duration_s=0.5, gains={"kp": 120.0},
                                radius_m=0.05)  # fmt: skip
        assert trial["spec"]["radius_m"] == 0.05 and trial["spec"]["kp"] == 120.0
        assert trial["spec"]["controller"] == "pid" and trial["spec"]["duration_s"] == 0.5
        lab.wait(trial["id"], timeout=30)
        with pytest.raises(LabError) as bad:
            lab.start_trial("circle", "pid", radius_m=5.0)
        assert bad.value.status == 422 and "radius_m" in bad.value.message


def test_a_second_start_is_409_trial_running_and_stop_ends_the_first(server):
    with Lab(server.url) as lab:
        first = lab.start_trial(duration_s=5.0)
        with pytest.raises(LabError) as busy:
            lab.start_trial(duration_s=1.0)
        assert busy.value.status == 409 and busy.value.code == "trial_running"
        assert first["id"] in busy.value.message and "409" in str(busy.value)
        assert lab.stop(first["id"])["status"] in ("stopping", "stopped")
        done = lab.wait(first["id"], timeout=30)
        assert done["status"] == "stopped" and done["result"]["steps"] < 5000


def test_wait_times_out_while_the_trial_runs_on(server):
    with Lab(server.url) as lab:
        trial = lab.start_trial(duration_s=5.0)
        with pytest.raises(TimeoutError):
            lab.wait(trial["id"], timeout=0.3)
        assert lab.trial(trial["id"])["status"] == "running"
        assert lab.estop()["trial"]["id"] == trial["id"]
        done = lab.wait(trial["id"], timeout=30)
        assert done["status"] == "aborted" and done["result"]["reason"] == "emergency stop"


def test_compare_returns_the_reduction_and_compare_png_a_png(server):
    with Lab(server.url) as lab:
        pid = lab.wait(lab.start_trial(controller="pid", duration_s=1.0)["id"], timeout=30)
        vg = lab.wait(lab.start_trial(controller="vg", duration_s=1.0)["id"], timeout=30)
        cmp = lab.compare(pid["recording"], vg["recording"])
        a, b = pid["result"]["mean_S"], vg["result"]["mean_S"]
        assert cmp["mean_S_reduction_percent"] == pytest.approx(100 * (a - b) / a, rel=1e-9)
        flipped = lab.compare(vg["recording"], pid["recording"])["mean_S_reduction_percent"]
        assert flipped == pytest.approx(100 * (b - a) / b, rel=1e-9)
        png = lab.compare_png(pid["recording"], vg["recording"])
        assert isinstance(png, bytes) and png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
        with pytest.raises(LabError) as unknown:
            lab.compare_png(pid["recording"], "nope.mcap")
        assert unknown.value.status == 404 and unknown.value.code == "unknown_recording"


def test_the_token_is_sent_and_its_absence_is_a_401(tmp_path):
    server = start_server(tmp_path, "--token", "s3cret-token")
    try:
        with Lab(server.url) as anon, Lab(server.url, token="s3cret-token") as auth:
            with pytest.raises(LabError) as refused:
                anon.start_trial(duration_s=0.5)
            assert refused.value.status == 401 and refused.value.code == "unauthorized"
            trial = auth.start_trial(duration_s=0.5)
            assert auth.wait(trial["id"], timeout=30)["status"] == "completed"
    finally:
        stop_server(server)


def test_an_unreachable_server_is_a_lab_error_with_status_0():
    url = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    with Lab(url, timeout=5) as lab, pytest.raises(LabError) as err:
        lab.health()
    assert err.value.status == 0 and err.value.code == "unreachable" and url in str(err.value)


def _example(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(EXAMPLE), *args], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)  # fmt: skip


def test_the_example_runs_pid_then_vg_and_prints_the_reduction(server):
    with Lab(server.url) as lab:
        before = len(lab.trials())
    out = _example("--url", server.url, "--duration", "1")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 3, out.stdout
    assert lines[0].startswith("PID") and lines[1].startswith("VG")
    assert all(" completed " in line for line in lines[:2])
    names = [re.search(r"recording (\S+\.mcap)$", line).group(1) for line in lines[:2]]
    assert all((server.recordings / n).is_file() for n in names)
    printed = re.fullmatch(r"mean-S reduction of VG vs PID: (-?\d+\.\d\d) %", lines[2])
    assert printed, lines[2]
    with Lab(server.url) as lab:
        expected = lab.compare(names[0], names[1])["mean_S_reduction_percent"]
        trials = lab.trials()[before:]  # the example's own (the server is shared)
    assert float(printed.group(1)) == pytest.approx(expected, abs=0.005)
    assert [t["spec"]["controller"] for t in trials] == ["pid", "vg"]
    assert all(t["spec"]["duration_s"] == 1.0 for t in trials)


def test_the_example_pointed_at_a_closed_port_exits_non_zero_with_a_sentence():
    url = f"http://127.0.0.1:{free_port()}"
    out = _example("--url", url, "--duration", "1")
    assert out.returncode == 2 and out.stdout == ""
    assert f"not reachable at {url}" in out.stderr and "vgc serve" in out.stderr
    assert "Traceback" not in out.stderr
