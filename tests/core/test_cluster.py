"""vgc_core.cluster: a batch, a tuning and the study's batches on a Dask cluster (a
LocalCluster of two worker processes on loopback, ``dask_scheduler`` in
tests/conftest.py) give exactly the numbers of a run on this machine's threads; a bad
address, a missing package or a worker with other kernels is one sentence."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from vgc_core import CirclePath, Controller, Simulator, plan_trial
from vgc_core.cluster import INSTALL_HINT, ClusterError, connect, run_batch
from vgc_core.controllers import PIDGains, ServoSettings, VGGains
from vgc_core.defaults import paper_gains
from vgc_core.fluctuation import sample_stride
from vgc_core.plants import TYPICAL_NOISE, TwoMassDrive
from vgc_core.tuning import tune


def _controllers(n: int = 13) -> list[Controller]:
    """PID and VG gain sets from a tenth to 30 times the paper's, each scoring
    differently (so a row put back in the wrong place would show)."""
    rng = np.random.default_rng(16)
    pid, vg = paper_gains("circle", "pid"), paper_gains("circle", "vg")
    out = []
    for i, (a, b) in enumerate(10.0 ** rng.uniform(-1, 1.5, (n, 2))):
        if i % 2:
            out.append(Controller(PIDGains(kp=pid.kp * a, ki=pid.ki, kd=pid.kd * b)))
        else:
            out.append(Controller(VGGains(k1=vg.k1 * a, ki=vg.ki, k2=vg.k2 * b)))
    return out


def _noisy_two_mass() -> Simulator:
    """A simulator whose packed plant is not the default one: it must reach the
    workers as it is here (noise put on with ``use_noise``), not rebuilt from defaults."""
    sim = Simulator(plant=TwoMassDrive())
    sim.use_noise(TYPICAL_NOISE)
    return sim


@pytest.mark.parametrize("make_sim", [Simulator, _noisy_two_mass], ids=["direct", "two_mass"])
def test_a_batch_on_the_cluster_scores_exactly_as_here(dask_scheduler, make_sim):
    sim = make_sim()
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, 0.4)
    controllers = _controllers()  # 13 over 2 worker threads: 4 chunks of unequal size
    here = run_batch(sim, controllers, plan, sample_stride(plan.dt))
    there = run_batch(sim, controllers, plan, sample_stride(plan.dt), scheduler=dask_scheduler)
    assert here.shape == (13, 4)
    assert len(np.unique(here[:, 0])) == 13  # every row its own
    assert np.array_equal(here, there, equal_nan=True)


def test_a_seeded_tuning_finds_the_same_gains_on_the_cluster(dask_scheduler):
    kwargs = dict(budget=24, duration_s=0.4, population=8, seed=3)
    here = tune("circle", "vg", **kwargs)  # type: ignore[arg-type]
    there = tune("circle", "vg", scheduler=dask_scheduler, **kwargs)  # type: ignore[arg-type]
    assert here.to_dict() == there.to_dict()
    assert there.evaluations == 24


def test_one_connection_serves_a_block_and_what_runs_inside_it(dask_scheduler, monkeypatch):
    """Inside ``connect`` the study's calls (no scheduler argument) use the cluster, and
    a nested ``connect`` to the same address is the same connection."""
    import vgc_core.cluster as cluster_module
    from vgc_study.actuators import _paper_gains_qualify

    sim = Simulator()
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, 0.3)
    here = _paper_gains_qualify(sim, ServoSettings(), plan)
    batches = []
    real = cluster_module.Cluster.batch
    monkeypatch.setattr(cluster_module.Cluster, "batch",
                        lambda self, *a: batches.append(self) or real(self, *a))  # fmt: skip
    with connect(dask_scheduler) as outer:
        with connect(dask_scheduler) as inner:
            assert inner is outer
        assert _paper_gains_qualify(sim, ServoSettings(), plan) == here
    assert batches == [outer]
    with connect(None) as nothing:  # None: local threads, nothing opened
        assert nothing is None
        run_batch(sim, _controllers(2), plan, sample_stride(plan.dt))
    assert batches == [outer]


def test_workers_with_other_sources_are_refused_at_connect(dask_scheduler, monkeypatch):
    """The LocalCluster's scheduler runs in this process (it sees the patched digest),
    its two workers in their own: they are the ones named."""
    import vgc_core.cluster as cluster_module

    monkeypatch.setattr(cluster_module, "SOURCE_DIGEST", "0123456789abcdef")
    with pytest.raises(ClusterError) as caught, connect(dask_scheduler):
        pass
    text = str(caught.value)
    assert text.startswith("other vgc_core sources than this machine's on worker tcp://")
    assert text.count("worker tcp://127.0.0.1:") == 2  # both workers, not the scheduler
    assert "the scheduler" not in text.split(" of the cluster")[0]
    assert "install the same vgc-lab" in text


def test_a_worker_refuses_a_task_from_other_sources(dask_scheduler):
    """A worker that joined after ``connect`` checked is caught by the task itself."""
    sim = Simulator()
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, 0.1)
    with connect(dask_scheduler) as cluster:
        assert cluster is not None
        cluster.digest = "0123456789abcdef"  # as if this client ran other sources
        with pytest.raises(ClusterError, match="a worker runs other vgc_core sources"):
            cluster.batch(sim, _controllers(2), plan, sample_stride(plan.dt))


@pytest.mark.parametrize("address,says", [
    ("garbage", "'garbage' is not a Dask scheduler address like tcp://HOST:8786"),
    ("tcp://127.0.0.1", "missing port"),
    ("nonsense://127.0.0.1:8786", "unknown scheme 'nonsense'"),
    ("tcp://127.0.0.1:9", "no Dask scheduler answered at tcp://127.0.0.1:9 within 1 s"),
])  # fmt: skip
def test_a_bad_address_is_one_sentence(address, says):
    with pytest.raises(ClusterError, match=says), connect(address, timeout_s=1):
        pass


def test_without_the_extra_the_error_names_it_and_local_runs_still_work(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    sim = Simulator()
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, 0.1)
    assert run_batch(sim, _controllers(2), plan, sample_stride(plan.dt)).shape == (2, 4)
    with pytest.raises(ClusterError, match=INSTALL_HINT.replace("[", r"\[").replace("]", r"\]")):
        run_batch(sim, _controllers(2), plan, sample_stride(plan.dt), scheduler="tcp://h:8786")


def test_local_runs_import_nothing_of_dask():
    code = ("import sys\nfrom vgc_core.tuning import tune\n"
            "tune('circle', 'pid', 2, duration_s=0.05)\n"
            "print(sorted({'dask', 'distributed', 'tornado'} & set(sys.modules)))\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)  # fmt: skip
    assert out.stdout.strip() == "[]"
