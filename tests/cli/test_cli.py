"""The ``vgc`` command, run as a real subprocess: exit codes, JSON output, messages."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from vgc_core import vg_gains
from vgc_core.defaults import paper_gains

_SCRIPT = Path(sys.executable).with_name("vgc")
_COMMAND = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "vgc_cli"]


def vgc(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*_COMMAND, *args], capture_output=True, text=True, timeout=180, cwd=cwd, check=False
    )


def one_json_line(proc: subprocess.CompletedProcess[str]) -> dict:
    lines = proc.stdout.splitlines()
    assert len(lines) == 1, proc.stdout
    return json.loads(lines[0])


def test_the_console_script_is_installed() -> None:
    assert _SCRIPT.exists(), f"{_SCRIPT} missing: is vgc-lab installed in this venv?"


# ------------------------------------------------------------------------ run


def test_run_vg_circle_prints_one_json_line() -> None:
    proc = vgc("run", "--path", "circle", "--controller", "vg", "--duration", "1", "--json")
    assert proc.returncode == 0, proc.stderr
    result = one_json_line(proc)
    for key in ("status", "steps", "mean_S", "mean_S_osc", "rms_error_m", "max_error_m",
                "lambda_norm", "kp", "kd"):  # fmt: skip
        assert key in result
    assert result["status"] == "completed"
    assert result["steps"] == 1000
    assert set(result["lambda_norm"]) == {"min", "max", "mean"}
    assert set(result["kp"]) >= {"min", "max"}
    assert set(result["kd"]) >= {"min", "max"}

    # the summaries are consistent with each other
    assert result["mean_S"] > 0.0 and math.isfinite(result["mean_S"])
    # the lag's slope is most of S (tests/core/test_loop.py): S_osc is a small part of it
    # (measured on this 1 s VG circle: 2.20e-7 / 1.12e-5 m^2 = 0.020)
    assert 0.0 < result["mean_S_osc"] < 0.05 * result["mean_S"]
    assert 0.0 < result["rms_error_m"] <= result["max_error_m"]
    lam = result["lambda_norm"]
    assert 0.0 < lam["min"] <= lam["mean"] <= lam["max"]
    # VG (Eq. 10): kp = k1 / |Lambda| and kd = k2 |Lambda|, with the paper's circle gains
    paper = paper_gains("circle", "vg")
    assert result["controller"]["kind"] == "vg"
    assert result["controller"]["gains"] == {"k1": paper.k1, "ki": paper.ki, "k2": paper.k2}
    kp_at_max, kd_at_max = vg_gains(paper.k1, paper.k2, lam["max"])
    kp_at_min, kd_at_min = vg_gains(paper.k1, paper.k2, lam["min"])
    assert result["kp"]["min"] == pytest.approx(kp_at_max, rel=1e-9)
    assert result["kp"]["max"] == pytest.approx(kp_at_min, rel=1e-9)
    assert result["kd"]["min"] == pytest.approx(kd_at_min, rel=1e-9)
    assert result["kd"]["max"] == pytest.approx(kd_at_max, rel=1e-9)
    assert result["path"]["kind"] == "circle"
    assert result["rate_hz"] == 1000.0


def test_run_pid_echoes_explicit_gains() -> None:
    proc = vgc("run", "--path", "circle", "--controller", "pid", "--kp", "170", "--ki", "17.5",
               "--kd", "2.2", "--duration", "0.5", "--json")  # fmt: skip
    result = one_json_line(proc)
    assert result["controller"]["kind"] == "pid"
    assert result["controller"]["gains"] == {"kp": 170.0, "ki": 17.5, "kd": 2.2}
    # fixed gains: the kp and kd ranges collapse onto them
    assert result["kp"] == {"min": 170.0, "max": 170.0, "mean": 170.0}
    assert result["kd"] == {"min": 2.2, "max": 2.2, "mean": pytest.approx(2.2)}
    assert result["steps"] == 500
    assert proc.returncode == (0 if result["status"] == "completed" else 1)


def test_run_without_json_prints_a_summary() -> None:
    proc = vgc("run", "--path", "circle", "--duration", "0.2")
    assert proc.returncode == 0, proc.stderr
    assert "completed" in proc.stdout
    assert "200 at 1000 Hz" in proc.stdout
    assert "mean S_osc" in proc.stdout


@pytest.mark.parametrize(("flag", "other"), [("--kp", "--k1/--k2"), ("--kd", "--k1/--k2")])
def test_pid_gain_with_vg_is_refused(flag: str, other: str) -> None:
    proc = vgc("run", "--controller", "vg", flag, "5", "--duration", "0.2", "--json")
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert f"{flag} = 5.0" in proc.stderr
    assert other in proc.stderr


def test_vg_gain_with_pid_is_refused() -> None:
    proc = vgc("run", "--controller", "pid", "--k1", "5", "--duration", "0.2")
    assert proc.returncode == 2
    assert "--k1" in proc.stderr


@pytest.mark.parametrize("rate", ["0", "-5", "1e6"])
def test_bad_rate_is_refused_naming_the_rate(rate: str) -> None:
    proc = vgc("run", "--rate", rate, "--duration", "0.2", "--json")
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "--rate" in proc.stderr
    assert "Hz" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_duration_is_refused_naming_the_duration() -> None:
    proc = vgc("run", "--duration", "0", "--json")
    assert proc.returncode == 2
    assert "--duration" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_unreachable_waypoint_is_rejected(tmp_path: Path) -> None:
    csv = tmp_path / "far.csv"
    # inside the workspace, then in under one control period to z = 1.2 m (arm: 0.87 m)
    csv.write_text("t,x,y,z\n0,0.1,0,0.8\n0.5,0.1,0,0.78\n0.5005,0.1,0,1.2\n", encoding="utf-8")
    proc = vgc("run", "--path", "waypoints", "--waypoints", str(csv), "--duration", "1", "--json")
    assert proc.returncode == 3
    result = one_json_line(proc)
    assert result["status"] == "rejected"
    assert result["steps"] == 0
    assert "t = 0.501 s" in result["reason"]
    assert "vgc: rejected" in proc.stderr
    assert "t = 0.501 s" in proc.stderr
    assert "reachable" in proc.stderr
    assert "1.2000" in proc.stderr


def test_reachable_waypoints_run(tmp_path: Path) -> None:
    csv = tmp_path / "near.csv"
    csv.write_text("# two points\nx,y,z\n0.1,0,0.8\n0.1,0.01,0.8\n", encoding="utf-8")
    proc = vgc("run", "--path", "waypoints", "--waypoints", "near.csv", "--duration", "1",
               "--json", cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = one_json_line(proc)
    assert result["status"] == "completed"
    assert result["path"]["points_m"] == [[0.1, 0.0, 0.8], [0.1, 0.01, 0.8]]


def test_waypoints_path_needs_a_file() -> None:
    proc = vgc("run", "--path", "waypoints", "--duration", "0.2")
    assert proc.returncode == 2
    assert "--waypoints" in proc.stderr


def test_bad_waypoints_file_is_refused_naming_the_line(tmp_path: Path) -> None:
    csv = tmp_path / "bad.csv"
    csv.write_text("x,y,z\n0.1,0,0.8\n0.1,oops,0.8\n", encoding="utf-8")
    proc = vgc("run", "--path", "waypoints", "--waypoints", str(csv), "--duration", "0.2")
    assert proc.returncode == 2
    assert "line 3" in proc.stderr
    missing = vgc("run", "--path", "waypoints", "--waypoints", str(tmp_path / "none.csv"))
    assert missing.returncode == 2
    assert "none.csv" in missing.stderr


def test_unknown_path_kind_is_a_usage_error() -> None:
    proc = vgc("run", "--path", "triangle")
    assert proc.returncode == 2
    assert "--path" in proc.stderr


# ---------------------------------------------------------------- sensitivity


def test_sensitivity_is_zero_along_z_at_the_straight_arm() -> None:
    proc = vgc("sensitivity", "--config", "0", "0", "0", "0", "--direction", "z", "--json")
    assert proc.returncode == 0, proc.stderr
    result = one_json_line(proc)
    assert result["lambda_norm"] == 0.0
    assert result["lambda"] == [0.0, 0.0, 0.0]
    assert result["direction"] == [0.0, 0.0, 1.0]
    assert result["config"] == [0.0, 0.0, 0.0, 0.0]


def test_sensitivity_is_positive_sideways_and_lambda_is_along_the_direction() -> None:
    proc = vgc("sensitivity", "--config", "0", "0", "0", "0", "--direction", "x", "--json")
    assert proc.returncode == 0, proc.stderr
    result = one_json_line(proc)
    assert result["lambda_norm"] > 0.0
    # Lambda is the unit direction scaled by |Lambda|
    assert result["lambda"] == pytest.approx([result["lambda_norm"], 0.0, 0.0])
    # the straight arm is symmetric: the same along -x (as a vector) and along y
    minus = one_json_line(
        vgc("sensitivity", "--config", "0", "0", "0", "0", "--direction=-x", "--json")
    )
    assert minus["lambda_norm"] == pytest.approx(result["lambda_norm"], rel=1e-9)
    assert minus["lambda"][0] == pytest.approx(-result["lambda_norm"], rel=1e-9)


@pytest.mark.parametrize("direction", ["w", "0,0,0", "1,2", "x,y,z"])
def test_bad_direction_is_refused(direction: str) -> None:
    proc = vgc("sensitivity", "--config", "0", "0", "0", "0", "--direction", direction)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "direction" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_sensitivity_needs_four_angles() -> None:
    proc = vgc("sensitivity", "--config", "0", "0", "0")
    assert proc.returncode == 2
    assert "--config" in proc.stderr


def test_run_on_the_two_mass_plant_records_it(tmp_path: Path) -> None:
    proc = vgc("run", "--plant", "two_mass", "--plant-option", "friction_n=2",
               "--plant-option", "backlash_m=20e-6", "--arm-damping-scale", "0.01",
               "--controller", "pid", "--kp", "18", "--ki", "2", "--kd", "0.2",
               "--duration", "0.3", "--recordings", str(tmp_path), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = one_json_line(proc)
    assert result["status"] == "completed"
    from vgc_core.recording.reader import Recording

    with Recording.open(result["recording"]) as rec:
        text = str(rec.metadata)
    assert "two_mass" in text and "backlash_m" in text and "damping_scale" in text


def test_run_on_the_paper_fit_geometry_records_it(tmp_path: Path) -> None:
    from vgc_core import GEOMETRY_PRESETS

    proc = vgc("run", "--geometry", "paper-fit", "--path", "circle", "--controller", "pid",
               "--duration", "0.3", "--recordings", str(tmp_path), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = one_json_line(proc)
    assert result["status"] == "completed"
    # the 2.2 mm rod circle puts |Lambda| on the circle near 140 (21 on the default)
    assert result["lambda_norm"]["mean"] > 100
    from vgc_core.recording.reader import Recording

    with Recording.open(result["recording"]) as rec:
        text = str(rec.metadata)
    assert repr(GEOMETRY_PRESETS["paper-fit"].rod_radius_m) in text


def test_a_geometry_preset_is_refused_on_the_serial_backend() -> None:
    proc = vgc("run", "--geometry", "paper-fit", "--backend", "serial", "--serial-port",
               "socket://127.0.0.1:1", "--no-record")  # fmt: skip
    assert proc.returncode == 2
    assert "--geometry" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--plant", "two_mass", "--plant-option", "fricton=2"], "friction_n"),
        (["--plant", "direct", "--plant-option", "backlash_m=1e-5"], "for direct"),
        (["--plant", "two_mass", "--plant-option", "backlash_m=wide"], "backlash_m"),
        (["--plant", "two_mass", "--plant-option", "friction_n=-1"], "friction_n"),
        (["--plant-option", "seed"], "NAME=VALUE"),
    ],
)
def test_bad_plant_options_are_refused_naming_the_field(args: list[str], named: str) -> None:
    proc = vgc("run", *args, "--duration", "0.2", "--no-record")
    assert proc.returncode == 2
    assert named in proc.stderr
    assert "Traceback" not in proc.stderr


def test_rig_takes_the_plant_options_and_refuses_bad_ones() -> None:
    proc = vgc("rig", "--plant", "direct", "--plant-option", "backlash_m=1e-5")
    assert proc.returncode == 2 and "backlash_m" in proc.stderr
