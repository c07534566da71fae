"""The tip tracker as a source of its own (issue 17): `--tracker board|none|sim|ndi`
against `vgc rig --no-tracker` (a board that announces no CAP_TRACKER) on a real pty,
through `vgc run` and `vgc serve`; and the NDI adapter with a fake object shaped like
scikit-surgerynditracker's NDITracker (there is no tracker hardware here)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tests.serial.conftest import RELAXED, read_command_log, rig_process
from tests.serial.test_serial_trials import vgc_run
from tests.server.conftest import start_server, stop_server
from vgc_core import BackendFault, CirclePath, Controller, InvalidParameter, run_trial
from vgc_core import serial_protocol as sp
from vgc_core.backends.base import SampleBlock
from vgc_core.backends.rig import VirtualRig
from vgc_core.backends.serial_robot import SerialLimits, SerialRobot
from vgc_core.backends.trackers import (
    NdiTracker,
    SimTracker,
    TipSample,
    TipTracker,
    load_tracker_config,
)
from vgc_core.defaults import paper_gains
from vgc_core.geometry import Geometry
from vgc_core.kinematics import tip_position, tip_position_batch
from vgc_core.recording import TOPIC_STATE, Recording

pytestmark = pytest.mark.usefixtures("compiled_kernels")


@pytest.fixture(scope="module")
def bare_rig(compiled_kernels, tmp_path_factory) -> Iterator[tuple[str, Path]]:
    """One `vgc rig --no-tracker` for the module (its address and command log): each
    host opens the pty afresh and shakes hands again, as after any trial."""
    log = tmp_path_factory.mktemp("bare-rig") / "commands.jsonl"
    with rig_process("--no-tracker", "--log-commands", str(log)) as (address, _proc):
        yield address, log


RESOLUTION_M = 5e-6
"""How closely a recorded tip matches the model's tip at the recorded configuration: the
recording keeps positions to 10 nm and angles to 1 urad (docs/recording-format.md), and
1 urad moves the 0.85 m arm's tip by about 1 um. A measured tip differs by ~0.1 mm."""


def _states(recording: str) -> tuple[dict, np.ndarray, np.ndarray]:
    """The recording's backend description, x_actual (n, 3) and config (n, 4)."""
    with Recording.open(recording) as rec:
        plant = json.loads(rec.metadata["plant"])
        states = [m for _t, m in rec.messages(TOPIC_STATE)]
    return plant, np.array([s["x_actual"] for s in states]), np.array([s["config"] for s in states])


def test_without_any_tracker_the_circle_runs_and_is_recorded_as_estimated(bare_rig, tmp_path):
    """The acceptance trial: a 3 s circle at 1 kHz on a board without a tracker."""
    address, _log = bare_rig
    code, result, err = vgc_run(address, tmp_path, "--tracker", "none", "--path", "circle",
                                "--controller", "vg", "--duration", "3", *RELAXED)  # fmt: skip
    assert code == 0 and result["status"] == "completed", (result, err)
    assert result["steps"] == 3000 and result["rms_error_m"] < 0.010
    plant, x, config = _states(result["recording"])
    assert plant["tip_source"] == "estimated" and plant["tracker"]["kind"] == "none"
    assert len(x) == 3000
    # The tip of every step is the model's at the estimated configuration.
    np.testing.assert_allclose(x, tip_position_batch(Geometry(), config), rtol=0,
                               atol=RESOLUTION_M)  # fmt: skip


def test_task_space_error_without_a_tracker_is_refused_before_anything_moves(bare_rig, tmp_path):
    address, log = bare_rig
    before = len(read_command_log(log))
    code, _result, err = vgc_run(address, tmp_path, "--tracker", "none", "--error-source",
                                 "task", "--duration", "1")  # fmt: skip
    assert code == 2, err
    assert (
        "--error-source = 'task' is not allowed: expected encoder with --tracker none: "
        "task-space error needs a tip tracker (use --tracker board, sim or ndi"
    ) in err
    time.sleep(0.2)  # anything the host had sent would be logged by now
    assert len(read_command_log(log)) == before  # not even a Hello
    assert not list(tmp_path.glob("*.mcap"))  # and no recording


def test_tracker_board_on_a_board_without_one_is_refused_at_connect(bare_rig, tmp_path):
    address, log = bare_rig
    before = len(read_command_log(log))
    code, result, err = vgc_run(address, tmp_path, "--duration", "1", *RELAXED)  # the default
    assert code == 1 and result["status"] == "aborted" and result["steps"] == 0, (result, err)
    assert (
        "the board did not announce a tip tracker (no CAP_TRACKER in its HelloAck), and "
        "--tracker board takes the tip from it: use --tracker none"
    ) in result["reason"]
    assert "--tracker ndi (a tracker on this PC)" in result["reason"]
    time.sleep(0.2)
    sent = [e["type"] for e in read_command_log(log)[before:]]
    assert sent == ["Hello"]  # refused on its HelloAck: nothing that moves went out


def test_a_simulated_tracker_adds_noise_of_its_size_at_its_rate(bare_rig, tmp_path):
    address, _log = bare_rig
    noise, rate = 5e-4, 100.0
    config_file = tmp_path / "sim.json"
    config_file.write_text(json.dumps({"rate_hz": rate, "noise_m": noise, "seed": 3}))
    code, result, err = vgc_run(address, tmp_path, "--tracker", "sim", "--tracker-config",
                                str(config_file), "--duration", "2", *RELAXED)  # fmt: skip
    assert code == 0 and result["status"] == "completed", (result, err)
    plant, x, config = _states(result["recording"])
    assert plant["tip_source"] == "sim" and plant["tracker"]["noise_m"] == noise
    # A sample is held until the next one: it is new where the tip changes. It was
    # taken from the previous step's estimate, so there it differs from that step's
    # model tip by the noise alone.
    new = np.flatnonzero(np.any(np.abs(x[1:] - x[:-1]) > 1e-7, axis=1)) + 1  # not rounding
    assert 0.7 * 2 * rate < len(new) < 1.5 * 2 * rate  # 100 Hz over the 2 s (wall) trial
    d = x[new] - tip_position_batch(Geometry(), config[new - 1])
    assert np.all(np.abs(d.mean(axis=0)) < 0.3 * noise)
    assert np.all((0.75 * noise < d.std(axis=0)) & (d.std(axis=0) < 1.25 * noise)), d.std(axis=0)
    # The tracker's own sample times, recorded beside the encoders': one per step each;
    # the tip's change where the tip does, at the tracker's rate; the encoders' every step.
    times = _sample_times(result["recording"])
    tip_t, enc_t = times["tip_time_s"], times["encoder_time_s"]
    assert tip_t.size == enc_t.size == result["steps"] == len(x)
    assert np.all(np.isfinite(tip_t)) and np.all(np.diff(tip_t) >= 0)
    changed = np.flatnonzero(np.diff(tip_t) > 0) + 1
    assert 0.7 * 2 * rate < len(changed) < 1.5 * 2 * rate
    assert np.median(np.diff(tip_t[changed])) == pytest.approx(1 / rate, rel=0.3)
    assert np.median(np.diff(enc_t)) == pytest.approx(1e-3, rel=0.3)  # the board's clock


def _sample_times(recording: str) -> dict[str, np.ndarray]:
    """The recording's sample_times.npz attachment, read with the plain mcap reader."""
    import io

    from mcap.reader import make_reader

    with open(recording, "rb") as f:
        found = [a for a in make_reader(f).iter_attachments() if a.name == "sample_times.npz"]
    assert len(found) == 1
    with np.load(io.BytesIO(found[0].data)) as npz:
        return {k: npz[k] for k in npz.files}


def test_the_server_threads_the_tracker_to_the_robot_process(bare_rig, tmp_path):
    address, _log = bare_rig
    server = start_server(tmp_path, "--backend", "serial", "--serial-port", address,
                          "--tracker", "none", "--no-scene", *RELAXED)  # fmt: skip
    try:
        with server.client() as c:
            robot = c.get("/api/robot").json()
            assert robot["description"]["tip_source"] == "estimated"
            refused = c.post("/api/trials", json={"path": {"kind": "circle"}, "duration_s": 1,
                                                  "error_source": "task"})  # fmt: skip
            assert refused.status_code == 422
            assert "task-space error needs a tip tracker" in refused.json()["message"]
    finally:
        stop_server(server)


def test_vgc_run_names_the_trackers_it_takes():
    proc = subprocess.run([sys.executable, "-m", "vgc_cli", "run", "--tracker", "bogus"],
                          capture_output=True, text=True, timeout=30)  # fmt: skip
    assert proc.returncode == 2
    assert "argument --tracker: invalid choice: 'bogus'" in proc.stderr
    assert "'board', 'none', 'sim', 'ndi'" in proc.stderr


def test_tracker_options_are_refused_in_words(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"rate_hz": 100, "colour": "red"}))
    with pytest.raises(InvalidParameter, match="only the keys rate_hz, noise_m, seed"):
        load_tracker_config(bad, "sim")
    with pytest.raises(InvalidParameter, match="a file only with --tracker sim or ndi"):
        load_tracker_config(bad, "none")
    with pytest.raises(InvalidParameter, match="a tracker rate from 1 to 10000 Hz"):
        SimTracker(Geometry(), lambda: np.zeros(4), rate_hz=0.0)
    from server.settings import Settings

    with pytest.raises(InvalidParameter, match="board \\(the default\\) with --backend sim"):
        Settings(tracker="none")


# -- the NDI adapter, with a fake of scikit-surgerynditracker's NDITracker -----------------


class FakeNDITracker:
    """Shaped like ``sksurgerynditracker.nditracker.NDITracker``: constructed with a
    settings dict (it connects there), ``start_tracking()``, ``get_frame()`` returning
    (port_handles, timestamps, frame_numbers, tracking, quality) with one 4x4 matrix in
    mm per tool (NaN when the tool is not seen), ``stop_tracking()``, ``close()``.

    ``pose()`` gives the tool's 4x4 pose in the tracker's frame (mm); a new frame
    number comes at ``rate_hz``, as the real device measures."""

    def __init__(self, settings: dict, pose=None, rate_hz: float = 40.0) -> None:
        self.settings = settings
        self.pose = pose or (lambda: np.eye(4))
        self.rate_hz = rate_hz
        self.calls: list[str] = ["init"]
        self.hidden = False
        self.fail: Exception | None = None
        self._t0 = time.monotonic()

    def start_tracking(self) -> None:
        self.calls.append("start_tracking")

    def get_frame(self):
        if self.fail is not None:
            raise self.fail
        number = int((time.monotonic() - self._t0) * self.rate_hz)
        matrix = np.full((4, 4), np.nan) if self.hidden else self.pose()
        quality = np.nan if self.hidden else 0.1
        return [10], [time.time()], [number], [matrix], [quality]

    def stop_tracking(self) -> None:
        self.calls.append("stop_tracking")

    def close(self) -> None:
        self.calls.append("close")


def _wait(predicate, timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


def test_the_ndi_adapter_maps_the_tool_into_the_base_frame_in_metres():
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot, [100.0, 20.0, -300.0]  # mm, in the tracker's frame
    base_from_tracker = np.eye(4)
    base_from_tracker[:3, 3] = [0.0, 0.0, 0.5]  # m
    fakes: list[FakeNDITracker] = []

    def factory(settings: dict) -> FakeNDITracker:
        fakes.append(FakeNDITracker(settings, lambda: pose))
        return fakes[-1]

    tracker = NdiTracker({"tracker type": "aurora"}, base_from_tracker=base_from_tracker,
                         tip_offset_m=(0.01, 0.0, 0.0), factory=factory)  # fmt: skip
    started = time.perf_counter()
    tracker.start()
    try:
        fake = fakes[0]
        assert fake.settings == {"tracker type": "aurora"}
        assert fake.calls == ["init", "start_tracking"]
        _wait(lambda: tracker.latest().valid)
        t, tip, valid = tracker.latest()
        # 0.1, 0.02, -0.3 m, plus the offset along the tool's x (the tracker's y), plus 0.5 z
        np.testing.assert_allclose(tip, [0.1, 0.03, 0.2], atol=1e-12)
        assert valid and t <= time.perf_counter()
        # The same frame polled again is not a new sample: its time stays.
        frames = tracker.frames
        _wait(lambda: tracker.frames > frames)
        first = tracker.latest().t
        _wait(lambda: tracker.frames > frames + 1)
        assert tracker.latest().t > first
        assert tracker.frames <= 40 * (time.perf_counter() - started) + 2  # 40 Hz, not 200
        fake.hidden = True  # the tool out of the field: NaN matrix and quality
        _wait(lambda: not tracker.latest().valid)
        fake.fail = OSError("the USB cable was pulled")
        with pytest.raises(BackendFault, match="NDI tracker failed: OSError: the USB cable"):
            _wait(lambda: tracker.latest() is None)
    finally:
        tracker.close()
    assert fakes[0].calls[-2:] == ["stop_tracking", "close"]


def test_without_the_ndi_library_the_fault_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "sksurgerynditracker", None)  # import fails here
    robot = SerialRobot("/dev/does-not-matter", tracker="ndi")
    with pytest.raises(BackendFault, match="pip install scikit-surgerynditracker"):
        robot.connect()  # the tracker starts before the port opens
    assert not robot.connected


def test_an_ndi_tracker_on_the_host_gives_the_tip_of_a_trial():
    """The adapter behind the serial backend, on an in-process rig without a tracker:
    the fake reports the rig's true tip in a tracker frame of its own (mm), the
    registration maps it back, and every step's tip time is beside its encoder time."""
    rig = VirtualRig(tracker=False, seed=2)
    tracker_from_base = np.eye(4)
    tracker_from_base[:3, :3] = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    tracker_from_base[:3, 3] = [0.2, -0.1, 0.3]  # m
    truth: list[np.ndarray] = []

    def pose() -> np.ndarray:
        m = np.eye(4)
        truth.append(tip_position(rig.geometry, rig.sim.state[:4]))
        m[:3, 3] = (tracker_from_base[:3, :3] @ truth[-1] + tracker_from_base[:3, 3]) * 1000.0
        return m

    tracker = NdiTracker(base_from_tracker=np.linalg.inv(tracker_from_base),
                         factory=lambda s: FakeNDITracker(s, pose))  # fmt: skip
    robot = SerialRobot(rig.open_pty(), limits=SerialLimits(reply_timeout_s=0.15,
                        rod_speed_m_s=3.0), watchdog_ms=400, tracker=tracker)  # fmt: skip
    rig.start()
    blocks: list[SampleBlock] = []
    try:
        result = run_trial(robot, Controller(paper_gains("circle", "vg")), CirclePath(),
                           duration_s=1.0, realtime=True, subscribers=[blocks.append])  # fmt: skip
        assert robot.hello is not None and not robot.hello.capabilities & sp.CAP_TRACKER
    finally:
        robot.shutdown()
        rig.stop()
    assert result.status == "completed", result.reason
    assert robot.describe()["tip_source"] == "ndi"
    x = np.concatenate([b.x_actual for b in blocks])
    model = tip_position_batch(robot.geometry, np.concatenate([b.config for b in blocks]))
    assert not np.allclose(x, model, atol=1e-6)  # the measured tip, not the model's
    # Every tip a step used is a true tip the fake reported, mapped back to the base frame.
    seen = np.array(truth)
    gaps = [np.min(np.linalg.norm(seen - tip, axis=1)) for tip in np.unique(x, axis=0)]
    assert max(gaps) < 1e-9
    tip_t, enc_t = np.array(robot.tip_times), np.array(robot.encoder_times)
    assert len(tip_t) == len(enc_t) == 1000 and np.all(np.isfinite(tip_t))
    assert np.all(np.diff(tip_t) >= 0) and np.all(np.diff(enc_t) >= 0)
    assert 20 <= len(np.unique(tip_t)) <= 60  # about 40 Hz over the 1 s trial


class _Stub(TipTracker):
    """A host tracker whose every sample is given by the test."""

    kind = "ndi"

    def __init__(self, sample: TipSample) -> None:
        self.sample = sample

    def latest(self) -> TipSample:
        return self.sample


def _take_tips_for(robot: SerialRobot, seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        robot._take_tip()
        time.sleep(0.005)


@pytest.mark.parametrize("why", ["invalid", "stale"])
def test_a_host_tracker_invalid_or_stale_too_long_stops_the_trial(why):
    t = time.perf_counter() - (1.0 if why == "stale" else 0.0)
    robot = SerialRobot("/dev/unused", tracker=_Stub(TipSample(t, np.ones(3), why == "stale")))
    with pytest.raises(BackendFault, match=r"invalid for more than 250 ms \(--tracker ndi\)"):
        _take_tips_for(robot, 0.5)


def test_no_tracker_is_never_a_fault():
    robot = SerialRobot("/dev/unused", tracker="none")
    _take_tips_for(robot, 0.35)
    assert not robot._tip_valid and np.all(np.isnan(robot.tip_times))
