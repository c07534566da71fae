"""The control loop on the simulator (results, subscribers, safety) and on a backend that
holds a block mid-way (exactly when a stop or an abort takes effect, and what it zeroes)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from tests.core.held_backend import ZERO, HeldBackend
from tests.waiting import wait_until
from vgc_core import (
    ArmDynamics,
    CirclePath,
    Controller,
    ControlLoop,
    DirectDrive,
    InvalidParameter,
    PIDGains,
    ServoSettings,
    Simulator,
    StepPath,
    VGGains,
    fluctuation_index,
    oscillation_index,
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
    s_osc = oscillation_index(err[::stride])
    assert result.mean_S_osc == pytest.approx(np.nanmean(s_osc), rel=1e-12)
    recorded_osc = np.concatenate([b.S_osc for b in blocks])
    np.testing.assert_allclose(recorded_osc[::stride], s_osc, rtol=1e-12, equal_nan=True)
    assert np.isnan(recorded_osc[: 4 * stride]).all() and np.isfinite(recorded_osc[40:]).all()
    assert result.to_dict()["mean_S_osc"] == result.mean_S_osc
    lam = np.concatenate([b.lambda_norm for b in blocks])
    assert result.lambda_norm.min == lam.min() and result.lambda_norm.max == lam.max()
    kp = np.concatenate([b.kp for b in blocks])
    if kind == "pid":
        assert result.kp.min == result.kp.max == 180.0
    else:
        np.testing.assert_allclose(kp, 10500.0 / np.clip(lam, 0.1, 1000.0))


@pytest.mark.parametrize("damping_per", ["coordinate", "platform"])
def test_on_the_default_circle_S_is_mostly_slope_not_oscillation(damping_per):
    """The simulated arm lags the circle smoothly, so S mostly measures the lag's slope
    inside each 40 ms window: S_osc, which removes that line, is a small part of S.
    Measured (3 s circle, the paper's gains), mean_S_osc / mean_S: with the damping of
    Eq. 16 (the default) PID 1.25e-2 (3.30e-11 / 2.64e-9 m^2), VG 9.3e-4; with the n c
    reading PID 8.8e-4, VG 9.3e-4. So the lighter arm lets PID oscillate relatively
    more than the (stiffer) paper-gain VG, and on the heavy one S is 99.9 % slope."""
    ratios = {}
    for kind in ("pid", "vg"):
        sim = Simulator(dynamics=ArmDynamics(damping_per=damping_per))
        result = run_trial(sim, Controller(paper_gains("circle", kind)), CirclePath(),
                           duration_s=3.0)  # fmt: skip
        assert result.status == "completed"
        ratios[kind] = result.mean_S_osc / result.mean_S
    assert 0 < ratios["vg"] < 0.01
    if damping_per == "platform":
        assert 0 < ratios["pid"] < 0.01
    else:
        assert ratios["vg"] < ratios["pid"] < 0.1


def test_stop_from_another_thread_ends_with_stopped(circle_plan):
    loop = ControlLoop(Simulator(), Controller(paper_gains("circle", "vg")), circle_plan,
                       realtime=True)  # fmt: skip
    first_block = threading.Event()
    loop.subscribe(lambda _block: first_block.set())
    # Once the trial runs (not on a timer: a cold compile can outlast any delay).
    stopper = threading.Thread(target=lambda: first_block.wait(60) and loop.stop())
    stopper.start()
    result = loop.run()
    stopper.join()
    assert result.status == "stopped"
    assert 0 < result.steps < circle_plan.steps


def _run_in_thread(loop: ControlLoop) -> tuple[threading.Thread, list, threading.Event]:
    results: list = []
    done = threading.Event()

    def target() -> None:
        try:
            results.append(loop.run())
        finally:
            done.set()

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread, results, done


def _held_loop(circle_plan, backend: HeldBackend) -> ControlLoop:
    # 10 steps per block; not realtime, so blocks follow each other at once
    return ControlLoop(backend, Controller(paper_gains("circle", "pid")), circle_plan,
                       block_s=0.01)  # fmt: skip


def test_abort_zeroes_the_outputs_inside_the_running_block_and_nothing_moves_after(circle_plan):
    """abort() itself zeroes the outputs, while a block is still running (on a robot:
    mid-motion), not the loop once that block has returned; no block starts after."""
    backend = HeldBackend(hold_block=2)
    loop = _held_loop(circle_plan, backend)
    thread, results, _done = _run_in_thread(loop)
    assert backend.held.wait(10), backend.whats()
    loop.abort("emergency stop pressed")  # from this thread, while block 2 runs
    zeroed = backend.index("zero_outputs")  # already, with block 2 still held
    assert "block_returned[2]" not in backend.whats()
    backend.release.set()
    thread.join(10)
    assert zeroed < backend.index("block_returned", 2)
    assert backend.commands_after_first_zero() == [], backend.whats()
    assert "run_block[3]" not in backend.whats()
    result = results[0]
    assert result.status == "aborted" and result.reason == "emergency stop pressed"
    assert result.steps == 3 * loop.block_steps  # blocks 0, 1 and the held one


def test_an_abort_preempted_right_after_zeroing_still_lets_no_block_start(circle_plan):
    """The aborting thread may lose the CPU just after zero_outputs: the loop must
    already know it is stopping, or it starts the next block and moves again."""
    backend = HeldBackend(hold_block=1)
    loop = _held_loop(circle_plan, backend)
    thread, results, done = _run_in_thread(loop)

    def preempted() -> None:  # zeroed; now the loop thread runs on while this one waits
        backend.release.set()
        wait_until(lambda: done.is_set() or "run_block[2]" in backend.whats(), 10,
                   "the loop neither ended nor started another block")  # fmt: skip

    assert backend.held.wait(10), backend.whats()
    backend.on_zero = preempted
    loop.abort("emergency stop pressed")
    thread.join(10)
    assert "run_block[2]" not in backend.whats(), backend.whats()
    assert backend.commands_after_first_zero() == []
    assert results[0].status == "aborted" and results[0].steps == 2 * loop.block_steps


def test_stop_ends_at_the_block_boundary_then_zeroes(circle_plan):
    backend = HeldBackend(hold_block=2)
    loop = _held_loop(circle_plan, backend)
    thread, results, _done = _run_in_thread(loop)
    assert backend.held.wait(10), backend.whats()
    loop.stop()
    backend.release.set()
    thread.join(10)
    assert backend.whats()[-2:] == ["block_returned[2]", "zero_outputs"], backend.whats()
    assert backend.commands_after_first_zero() == []
    assert results[0].status == "stopped" and results[0].steps == 3 * loop.block_steps


@pytest.mark.parametrize("how", ["stop", "abort"])
def test_stop_or_abort_before_the_run_prepares_nothing(circle_plan, how):
    """The server's stop during planning: the loop exists, run() has not started. A
    hardware backend's prepare() moves the arm to the start, so it must not be called."""
    backend = HeldBackend()
    loop = _held_loop(circle_plan, backend)
    if how == "stop":
        loop.stop()
    else:
        loop.abort("emergency stop")
    result = loop.run()
    assert "prepare" not in backend.whats() and "run_block[0]" not in backend.whats()
    assert all(c.volts == ZERO for c in backend.calls)
    assert result.steps == 0 and result.duration_s == 0.0
    if how == "stop":
        assert result.status == "stopped" and result.reason == "stopped on request"
    else:
        assert result.status == "aborted" and result.reason == "emergency stop"
        assert backend.whats() == ["zero_outputs"]  # by abort() itself


def test_unstable_gains_are_aborted_by_the_safety_limit(circle_plan):
    wild = Controller(PIDGains(kp=200.0, ki=0.0, kd=40.0))  # derivative chatter at 1 kHz
    strong = Simulator(plant=DirectDrive(force_limit_n=1e7))
    result = ControlLoop(strong, wild, circle_plan).run()
    assert result.status == "aborted"
    assert "safety limit" in result.reason or "non-finite" in result.reason
    assert result.steps < circle_plan.steps


def test_the_safety_limit_stops_at_its_value_and_records_nothing_beyond_it(circle_plan):
    """The limit is the number given, not a looser one, and the first sample beyond it
    is the first one not recorded (the simulator is deterministic: the same trial with
    and without the limit is the same up to it)."""
    gains = Controller(paper_gains("circle", "pid"))
    free = ControlLoop(Simulator(), gains, circle_plan)
    blocks = _collect(free)
    free.run()
    err = np.linalg.norm(np.concatenate([b.tracking_error for b in blocks]), axis=1)
    limit = 0.5 * float(err.max())
    first_bad = int(np.argmax(err > limit))
    assert 0 < first_bad < circle_plan.steps - 1
    limited = ControlLoop(Simulator(), gains, circle_plan, max_error_m=limit)
    kept_blocks = _collect(limited)
    result = limited.run()
    assert result.status == "aborted"
    assert f"exceeded the {limit * 1000:.0f} mm safety limit" in result.reason
    kept = np.linalg.norm(np.concatenate([b.tracking_error for b in kept_blocks]), axis=1)
    assert result.steps == len(kept) == first_bad
    assert kept.max() <= limit
    np.testing.assert_array_equal(kept, err[:first_bad])


class _NaNVoltsAt(Simulator):
    """A simulator whose commanded voltage turns NaN at one step (a broken law or a
    driver returning garbage) while the tracking error stays finite."""

    def __init__(self, step: int) -> None:
        super().__init__()
        self.step = step

    def run_block(self, controller, servo, plan, block):  # noqa: ANN001 - Backend's own
        out = super().run_block(controller, servo, plan, block)
        i = self.step - block.first
        if 0 <= i < len(block):
            block.voltage[i, 2] = np.nan
        return out


def test_a_non_finite_voltage_aborts_and_says_so(circle_plan):
    loop = ControlLoop(_NaNVoltsAt(700), Controller(paper_gains("circle", "pid")), circle_plan)
    result = loop.run()
    assert result.status == "aborted" and result.steps == 700
    assert "voltage" in result.reason and "non-finite" in result.reason, result.reason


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
    assert result.mean_S is None and result.mean_S_osc is None
    np.testing.assert_array_equal(sim.state, before)


def test_batched_scores_equal_single_runs_under_every_thread_count(circle_plan):
    """The batch's rows are shared among 1, 2 and 3 threads; every row must equal its
    single run (a race on shared scratch, what broke the prange version, would not)."""
    sim = Simulator()
    controllers = [
        Controller(paper_gains("circle", "vg")),
        Controller(paper_gains("circle", "pid")),
        Controller(PIDGains(kp=90.0, ki=10.0, kd=1.0)),
        Controller(VGGains(k1=6000.0, ki=19.0, k2=0.03)),
        Controller(VGGains(k1=15000.0, ki=19.0, k2=0.05)),
    ]
    singles = [ControlLoop(Simulator(), c, circle_plan).run() for c in controllers]
    stride = sample_stride(circle_plan.dt)
    for workers in (1, 2, 3):
        scores = batch_scores(sim, controllers, circle_plan, stride, workers=workers)
        for single, row in zip(singles, scores, strict=True):
            assert row[0] == pytest.approx(single.mean_S, rel=1e-9)
            assert row[1] == pytest.approx(single.rms_error_m, rel=1e-9)
            assert row[2] == pytest.approx(single.max_error_m, rel=1e-9)
            assert row[3] == 1.0
    with pytest.raises(InvalidParameter, match="workers"):
        batch_scores(sim, controllers, circle_plan, stride, workers=0)
