"""The control loop on the simulator: results, subscribers, stop, abort, safety."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from vgc_core import (
    CirclePath,
    Controller,
    ControlLoop,
    DirectDrive,
    PIDGains,
    ServoSettings,
    Simulator,
    StepPath,
    fluctuation_index,
    plan_trial,
    run_trial,
    sample_stride,
)
from vgc_core.backends.simulator import batch_scores
from vgc_core.defaults import paper_gains


@pytest.fixture(scope="module")
def circle_plan():
    from vgc_core import Geometry

    return plan_trial(Geometry(), CirclePath(), 1000.0, 10.0)


def _collect(loop: ControlLoop) -> list:
    blocks: list = []
    loop.subscribe(blocks.append)
    return blocks


@pytest.mark.parametrize("kind", ["pid", "vg"])
def test_trial_completes_and_result_matches_the_samples(circle_plan, kind):
    loop = ControlLoop(Simulator(), Controller(paper_gains("circle", kind)), circle_plan)
    blocks = _collect(loop)
    result = loop.run()
    assert result.status == "completed" and result.steps == circle_plan.steps
    t = np.concatenate([b.t for b in blocks])
    np.testing.assert_allclose(t, circle_plan.t)  # every step once, in order
    err = np.concatenate([b.tracking_error for b in blocks])
    norms = np.linalg.norm(err, axis=1)
    assert result.rms_error_m == pytest.approx(np.sqrt(np.mean(norms**2)))
    assert result.max_error_m == pytest.approx(norms.max())
    assert 0 < result.max_error_m < 0.01  # follows the circle within 10 mm
    stride = sample_stride(circle_plan.dt)
    s = fluctuation_index(err[::stride])
    assert result.mean_S == pytest.approx(np.nanmean(s), rel=1e-12)
    recorded_s = np.concatenate([b.S for b in blocks])[::stride]
    np.testing.assert_allclose(recorded_s, s, equal_nan=True)
    lam = np.concatenate([b.lambda_norm for b in blocks])
    assert result.lambda_norm.min == lam.min() and result.lambda_norm.max == lam.max()
    kp = np.concatenate([b.kp for b in blocks])
    if kind == "pid":
        assert result.kp.min == result.kp.max == 180.0
    else:
        np.testing.assert_allclose(kp, 10500.0 / np.clip(lam, 0.1, 1000.0))


def test_stop_from_another_thread_ends_with_stopped(circle_plan):
    loop = ControlLoop(Simulator(), Controller(paper_gains("circle", "vg")), circle_plan,
                       realtime=True)  # fmt: skip
    timer = threading.Timer(0.2, loop.stop)
    timer.start()
    result = loop.run()
    assert result.status == "stopped"
    assert 0 < result.steps < circle_plan.steps


def test_abort_zeroes_outputs_and_says_why(circle_plan):
    sim = Simulator()
    zeroed = []
    sim.zero_outputs = lambda: zeroed.append(True)  # type: ignore[method-assign]
    loop = ControlLoop(sim, Controller(paper_gains("circle", "pid")), circle_plan, realtime=True)
    threading.Timer(0.1, loop.abort, args=("emergency stop pressed",)).start()
    result = loop.run()
    assert result.status == "aborted" and result.reason == "emergency stop pressed"
    assert zeroed


def test_unstable_gains_are_aborted_by_the_safety_limit(circle_plan):
    wild = Controller(PIDGains(kp=200.0, ki=0.0, kd=40.0))  # derivative chatter at 1 kHz
    strong = Simulator(plant=DirectDrive(force_limit_n=1e7))
    result = ControlLoop(strong, wild, circle_plan).run()
    assert result.status == "aborted"
    assert "safety limit" in result.reason or "non-finite" in result.reason
    assert result.steps < circle_plan.steps


def test_integral_preload_removes_the_start_up_transient(circle_plan):
    gains = paper_gains("circle", "pid")

    def early_error(settings: ServoSettings) -> float:
        loop = ControlLoop(Simulator(), Controller(gains, settings), circle_plan)
        blocks = _collect(loop)
        loop.run()
        err = np.linalg.norm(np.concatenate([b.tracking_error for b in blocks]), axis=1)
        return float(err[:300].max())  # the first 0.3 s, while the circle starts slowly

    assert early_error(ServoSettings(preload_integral=False)) > 3 * early_error(ServoSettings())


def test_unreachable_path_is_rejected_before_anything_moves():
    sim = Simulator()
    before = sim.state.copy()
    far = StepPath(start=(0, 0.3, 0, 0.3), displacement_m=(0.5, 0, 0))
    result = run_trial(sim, Controller(paper_gains("step", "pid")), far, duration_s=1.0)
    assert result.status == "rejected" and "path refused" in result.reason
    np.testing.assert_array_equal(sim.state, before)


def test_batched_scores_equal_single_runs(circle_plan):
    sim = Simulator()
    controllers = [
        Controller(paper_gains("circle", "vg")),
        Controller(paper_gains("circle", "pid")),
        Controller(PIDGains(kp=90.0, ki=10.0, kd=1.0)),
    ]
    scores = batch_scores(sim, controllers, circle_plan, sample_stride(circle_plan.dt))
    for c, row in zip(controllers, scores, strict=True):
        single = ControlLoop(Simulator(), c, circle_plan).run()
        assert row[0] == pytest.approx(single.mean_S, rel=1e-9)
        assert row[1] == pytest.approx(single.rms_error_m, rel=1e-9)
        assert row[2] == pytest.approx(single.max_error_m, rel=1e-9)
        assert row[3] == 1.0
