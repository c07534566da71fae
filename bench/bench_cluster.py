"""The same sweeps on this machine's threads and on a Dask cluster (docs/cluster.md).

Without ``--scheduler`` it starts a LocalCluster of ``--workers`` worker processes (one
thread each) on loopback; with it, it uses that scheduler's workers. Measured, median of
``--repeat`` runs each: a batch of 2 gain sets on a 0.1 s trial (the fixed cost of a
batch), one batch of ``--batch`` VG gain sets on the 10 s circle (``run_batch``), and a
seeded ``tune`` of VG on the 10 s circle (``--budget`` trials, population 16, one batch
per generation). Every cluster result is checked equal to the local one. On one
machine a cluster cannot be faster than the threads (the same cores do the same work,
plus the transfers): what it shows there is the overhead.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from vgc_core import CirclePath, Controller, Simulator, VGGains, plan_trial  # noqa: E402
from vgc_core.cluster import connect, run_batch  # noqa: E402
from vgc_core.defaults import paper_gains  # noqa: E402
from vgc_core.fluctuation import sample_stride  # noqa: E402
from vgc_core.tuning import tune  # noqa: E402


def _median(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _gain_sets(n: int) -> list[Controller]:
    vg = paper_gains("circle", "vg")
    rng = np.random.default_rng(0)
    return [Controller(VGGains(k1=vg.k1 * a, ki=vg.ki, k2=vg.k2 * b))
            for a, b in 10.0 ** rng.uniform(-1, 1, (n, 2))]  # fmt: skip


def _measure(address: str, args: argparse.Namespace) -> None:
    sim = Simulator()
    plan = plan_trial(sim.geometry, CirclePath(), 1000.0, 10.0)
    ctrls = _gain_sets(args.batch)
    stride = sample_stride(plan.dt)
    tiny = plan_trial(sim.geometry, CirclePath(), 1000.0, 0.1)
    jobs: list[tuple[str, Callable[[], object]]] = [
        ("batch of 2 gain sets, 0.1 s circle (the fixed cost of a batch)",
         lambda: run_batch(sim, ctrls[:2], tiny, stride)),
        (f"batch of {args.batch} VG gain sets, 10 s circle",
         lambda: run_batch(sim, ctrls, plan, stride)),
        (f"tune VG on the 10 s circle, budget {args.budget}",
         lambda: tune("circle", "vg", args.budget, simulator=sim).to_dict()),
    ]  # fmt: skip
    run_batch(sim, ctrls[:2], plan, stride)  # kernels loaded before timing
    local = [_median(job, args.repeat) for _, job in jobs]
    t0 = time.perf_counter()
    with connect(address) as cluster:  # run_batch and tune inside use the cluster
        assert cluster is not None
        connected = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_batch(sim, ctrls[:2], plan, stride)  # the workers import vgc_core, load kernels
        warm = time.perf_counter() - t0
        threads = cluster.threads()
        remote = [_median(job, args.repeat) for _, job in jobs]
    print(f"cluster: {address}, {threads} worker thread(s); this machine: "
          f"{os.cpu_count()} cores; connect {connected:.2f} s, first batch (workers load "
          f"the kernels) {warm:.2f} s")  # fmt: skip
    for (name, _), (t_local, a), (t_remote, b) in zip(jobs, local, remote, strict=True):
        same = np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b
        print(f"{name}: local {t_local:.3f} s, cluster {t_remote:.3f} s "
              f"({t_remote / t_local:.2f}x), identical: {same}")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scheduler", help="use this scheduler (default: a LocalCluster here)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster workers (2)")
    p.add_argument("--batch", type=int, default=64, help="gain sets in the batch (64)")
    p.add_argument("--budget", type=int, default=96, help="tuning budget (96)")
    p.add_argument("--repeat", type=int, default=3, help="runs per figure (3)")
    args = p.parse_args()
    if args.scheduler:
        _measure(args.scheduler, args)
        return
    import distributed

    with distributed.LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                  processes=True, host="127.0.0.1",
                                  dashboard_address=None) as lc:  # fmt: skip
        _measure(lc.scheduler_address, args)


if __name__ == "__main__":
    main()
