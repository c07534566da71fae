"""``vgc recordings``: list (through the folder's index), annotate and recover recordings."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict, cast

from .choices import SORT_KEYS

if TYPE_CHECKING:  # vgc_core is imported by the commands, not to print --help
    from vgc_core.recording.index import RecordingIndex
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
    ls.add_argument("--tag", help="only those with this tag")
    ls.add_argument("--controller", choices=("pid", "vg"), help="only this controller")
    ls.add_argument("--path", dest="path_kind", help="only this path kind")
    ls.add_argument("--experiment", help="only this experiment's trials (its id)")
    ls.add_argument("--search", help="a text in the name, notes or condition")
    ls.add_argument("--sort", default="start_time", choices=SORT_KEYS, help="sort key")
    ls.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ls.set_defaults(handler=execute_ls)
    note = rsub.add_parser("note", help="set a recording's notes (kept beside the files)")
    note.add_argument("name", help="the recording's file name")
    note.add_argument("text", help="the notes ('' clears them)")
    note.add_argument("--dir", default="recordings", help="recordings folder")
    note.set_defaults(handler=execute_note)
    tag = rsub.add_parser("tag", help="add (or --remove) tags of a recording")
    tag.add_argument("name", help="the recording's file name")
    tag.add_argument("tags", nargs="*", help="tags to add (1-40 characters each)")
    tag.add_argument("--remove", nargs="*", default=[], help="tags to take off")
    tag.add_argument("--dir", default="recordings", help="recordings folder")
    tag.set_defaults(handler=execute_tag)
    rec = rsub.add_parser(
        "recover", help="rewrite a cut-short or damaged recording into a new indexed file"
    )
    rec.add_argument("file", help="the recording to recover (it is not modified)")
    rec.add_argument("--out", help="the new file (default <name>.recovered.mcap)")
    rec.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    rec.set_defaults(handler=execute_recover)


class _Listed(TypedDict):
    """The fields of an index row (``RecordingIndex.query``) that the table shows."""

    name: str
    start_time: str | None
    duration_s: float | None
    backend: str
    controller: str
    path_kind: str
    mean_S: float | None
    status: str
    tags: list[str]


def _fmt_s(value: float | None) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.3g}"


def execute_ls(args: argparse.Namespace) -> int:
    from vgc_core.recording.index import Query

    query = Query(path_kind=args.path_kind, controller=args.controller, tag=args.tag,
                  experiment=args.experiment, text=args.search, sort=args.sort,
                  descending=args.sort in ("start_time", "size_bytes"))  # fmt: skip
    idx = _index(args.dir)
    rows = idx.query(query) if idx is not None else []
    if args.json:
        print_json({"folder": args.dir, "recordings": rows})
        return 0
    if not rows:
        print(f"no recordings in {args.dir}" + (" that match" if _filtered(args) else ""))
        return 0
    head = (
        f"{'name':<40} {'start (UTC)':<20} {'dur s':>7} {'backend':<7} {'ctl':<4} "
        f"{'path':<9} {'mean S':>9} {'status':<10} tags"
    )
    print(head)
    for s in cast(list[_Listed], rows):  # the index's rows are JSON objects of these fields
        start = (s["start_time"] or "")[:19].replace("T", " ")
        dur = "-" if s["duration_s"] is None else f"{s['duration_s']:.2f}"
        print(f"{s['name']:<40} {start:<20} {dur:>7} {s['backend']:<7} {s['controller']:<4} "
              f"{s['path_kind']:<9} {_fmt_s(s['mean_S']):>9} {s['status']:<10} "
              f"{', '.join(s['tags'])}".rstrip())  # fmt: skip
    return 0


def _filtered(args: argparse.Namespace) -> bool:
    return any((args.tag, args.controller, args.path_kind, args.experiment, args.search))


def execute_note(args: argparse.Namespace) -> int:
    return _annotate(args, notes=args.text)


def execute_tag(args: argparse.Namespace) -> int:
    from vgc_core.recording.index import Query

    idx = _index(args.dir)
    if idx is None:
        return fail(f"no recordings folder {args.dir}")
    current = next((r["tags"] for r in idx.query(Query(text=args.name)) if r["name"] == args.name),
                   None)  # fmt: skip
    if current is None:
        return fail(f"no recording named {args.name!r} in {args.dir}")
    tags = [t for t in current + args.tags if t not in args.remove]
    return _annotate(args, tags=list(dict.fromkeys(tags)), idx=idx)


def _index(folder: str) -> RecordingIndex | None:
    from vgc_core.recording.index import RecordingIndex

    return RecordingIndex(folder) if Path(folder).is_dir() else None


def _annotate(args: argparse.Namespace, notes=None, tags=None, idx=None) -> int:
    from vgc_core.errors import VgcError

    idx = idx or _index(args.dir)
    if idx is None:
        return fail(f"no recordings folder {args.dir}")
    try:
        row = idx.annotate(args.name, notes=notes, tags=tags)
    except VgcError as err:
        return fail(str(err))
    print(f"{row['name']}: notes {row['notes']!r}, tags [{', '.join(row['tags'])}]")
    return 0


def execute_recover(args: argparse.Namespace) -> int:
    from vgc_core import NotARecording
    from vgc_core.recording import recover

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
