"""``vgc recordings``: list and recover recordings."""

from __future__ import annotations

import argparse
import math

from vgc_core import NotARecording
from vgc_core.recording import list_recordings, recover

from .output import fail, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "recordings",
        help="list or recover recordings",
        description="List the recordings in a folder, or recover a damaged one.",
    )
    rsub = p.add_subparsers(dest="action", required=True)
    ls = rsub.add_parser("ls", help="list recordings with their summaries")
    ls.add_argument("--dir", default="recordings", help="recordings folder (default ./recordings)")
    ls.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ls.set_defaults(handler=execute_ls)
    rec = rsub.add_parser(
        "recover", help="rewrite a cut-short or damaged recording into a new indexed file"
    )
    rec.add_argument("file", help="the recording to recover (it is not modified)")
    rec.add_argument("--out", help="the new file (default <name>.recovered.mcap)")
    rec.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    rec.set_defaults(handler=execute_recover)


def _fmt_s(value: float | None) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.3g}"


def execute_ls(args: argparse.Namespace) -> int:
    summaries = list_recordings(args.dir)
    if args.json:
        print_json({"folder": args.dir, "recordings": [s.to_dict() for s in summaries]})
        return 0
    if not summaries:
        print(f"no recordings in {args.dir}")
        return 0
    head = (
        f"{'name':<40} {'start (UTC)':<20} {'dur s':>7} {'backend':<7} {'ctl':<4} "
        f"{'path':<9} {'mean S':>9} status"
    )
    print(head)
    for s in summaries:
        start = s.start_time[:19].replace("T", " ")
        dur = "-" if s.duration_s is None else f"{s.duration_s:.2f}"
        print(f"{s.name:<40} {start:<20} {dur:>7} {s.backend:<7} {s.controller:<4} "
              f"{s.path_kind:<9} {_fmt_s(s.mean_S):>9} {s.status}")  # fmt: skip
    return 0


def execute_recover(args: argparse.Namespace) -> int:
    try:
        out = recover(args.file, args.out)
    except NotARecording as err:
        return fail(str(err))
    except FileExistsError:
        return fail(f"{args.out or 'the recovered file'} already exists: choose another --out")
    except FileNotFoundError as err:
        return fail(f"no such file: {err.filename}")
    if args.json:
        print_json({"source": args.file, "recovered": str(out)})
    else:
        print(f"recovered into {out}")
    return 0
