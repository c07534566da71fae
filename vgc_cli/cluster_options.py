"""``--scheduler ADDRESS``: the option of the commands whose simulations can run on a
Dask cluster (``vgc_core.cluster``; docs/cluster.md).

Defined here without importing vgc_core or distributed, so that ``vgc --help`` and
usage errors stay instant (tests/cli/test_startup.py); the cluster's package is
imported only by a command given an address.
"""

from __future__ import annotations

import argparse


def add_scheduler_option(p: argparse.ArgumentParser, what: str) -> None:
    """``--scheduler``: run ``what`` on the cluster of that Dask scheduler."""
    p.add_argument(
        "--scheduler", metavar="ADDRESS",
        help=f"run {what} on the workers of this Dask scheduler (e.g. tcp://HOST:8786; "
             "needs pip install 'vgc-lab[cluster]'; docs/cluster.md); the same results, "
             "default: this machine's cores",
    )  # fmt: skip
