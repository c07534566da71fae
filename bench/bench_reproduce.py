"""The full reproduction study as a benchmark: wall time per experiment.

    .venv/bin/python bench/bench_reproduce.py            # full study into a temp folder
    .venv/bin/python bench/bench_reproduce.py --quick    # the CI-sized pipeline
    .venv/bin/python bench/bench_reproduce.py --out docs # and keep the report

Results in docs/performance.md ("Reproduction study"). Run it under `nice` on a shared
machine: the tuning uses both cores.
"""

from __future__ import annotations

import argparse
import os
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")

from vgc_study.report import reproduce  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="the quick mode instead of the full")
    p.add_argument("--out", help="keep the report here (default: a temp folder)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        result = reproduce(args.out or tmp, quick=args.quick, seed=args.seed,
                           progress=lambda s: print(s, flush=True))  # fmt: skip
    print(f"{'experiment':<16} {'wall (s)':>9}")
    for name, seconds in result.seconds.items():
        print(f"{name:<16} {seconds:9.1f}")
    print(f"{'total':<16} {result.total_s:9.1f}  ({'quick' if args.quick else 'full'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
