"""Entry point of the ``vgc`` command."""

from __future__ import annotations

import os

# Two cores: one BLAS/OpenMP thread each, or the simulator's threads oversubscribe.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402

from . import (  # noqa: E402
    compare,
    experiment,
    recordings,
    reproduce,
    rig,
    run,
    sensitivity,
    serve,
    tune,
)


class _Parser(argparse.ArgumentParser):
    """argparse that exits with status 2 and one clear sentence on bad input."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"vgc: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="vgc",
        description="Run, record and compare variable-gain control trials on a continuum robot.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run.register(sub)
    sensitivity.register(sub)
    recordings.register(sub)
    compare.register(sub)
    serve.register(sub)
    rig.register(sub)
    tune.register(sub)
    reproduce.register(sub)
    experiment.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.handler(args))


if __name__ == "__main__":
    raise SystemExit(main())
