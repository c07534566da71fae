"""Shared fixtures: the default geometry and a random generator with a fixed seed."""

from __future__ import annotations

import numpy as np
import pytest

from vgc_core import ArmDynamics, Geometry


@pytest.fixture
def geometry() -> Geometry:
    return Geometry()


@pytest.fixture
def dynamics() -> ArmDynamics:
    return ArmDynamics()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20211)


def random_configs(rng: np.random.Generator, n: int, limit: float = 0.5) -> np.ndarray:
    """n random configurations with every angle in [-limit, limit] rad."""
    return rng.uniform(-limit, limit, size=(n, 4))


@pytest.fixture(scope="session")
def compiled_kernels() -> None:
    """``compile_kernels()`` once per test session (see there)."""
    compile_kernels()


def compile_kernels() -> None:
    """Compile (or load) once, in this process, the code that `vgc rig`, `vgc run
    --backend serial` and `vgc serve` compile at start-up, so that the compile cache is
    full before they start. With an empty cache each takes 25-80 s on this machine,
    longer than the deadlines the tests give them (vgc serve's health in 60 s, a
    vgc run in 90 s): without this, whether tests/serial passed depended on what had
    run before it."""
    from vgc_core import (
        CirclePath,
        Controller,
        Simulator,
        StepPath,
        run_trial,
        velocity_sensitivity,
        workspace_map,
    )
    from vgc_core.backends.rig import VirtualRig
    from vgc_core.backends.serial_robot import SerialRobot
    from vgc_core.defaults import paper_gains

    VirtualRig().warm_up()  # the plant behind the protocol
    SerialRobot("unused").warm_up()  # the host's step and estimator
    # The server's warm-up trial (a step) and the planner (simulator blocks, fluctuation).
    for kind, path in (("step", StepPath()), ("circle", CirclePath())):
        run_trial(Simulator(), Controller(paper_gains(kind, "vg")), path, duration_s=0.05)
    # What the server's worker processes run (server/jobs.py).
    velocity_sensitivity(Geometry(), np.zeros(4), "x")
    workspace_map(Geometry(), "x", 3)


@pytest.fixture(scope="session")
def dask_scheduler(compiled_kernels):
    """The address of a Dask LocalCluster of two worker processes on loopback, shared by
    the cluster tests (tests/core/test_cluster.py, tests/cli/test_cluster_cli.py): it
    takes a second to start and each worker another to load the kernels. The batch
    kernel is loaded here first, so that the two workers read a full compile cache
    instead of both compiling it (30 s on a fresh machine)."""
    import distributed

    from vgc_core import CirclePath, Controller, Simulator, plan_trial
    from vgc_core.backends.simulator import batch_scores
    from vgc_core.defaults import paper_gains

    sim = Simulator()
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, 0.05)
    batch_scores(sim, [Controller(paper_gains("circle", "vg"))], plan, 10)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:  # fmt: skip
        yield cluster.scheduler_address
