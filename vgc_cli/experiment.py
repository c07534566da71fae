"""``vgc experiment``: run an experiment file, and report on one.

``run FILE`` runs it here, on the simulator, as fast as it computes (recorded into
``--recordings``, its state written to ``<recordings>/experiments/<id>.json`` after
every run, the same file `vgc serve` keeps: a server started on that folder lists it,
and resumes it if it was interrupted); with ``--server URL`` it is queued on that
server instead and followed until it ends. ``report ID|FILE`` prints the summary
(per condition mean and 95 % CI; per PID/VG pair the reduction and its verdict) and
with ``--figure`` writes the condition means with their intervals as a PNG.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .cluster_options import add_scheduler_option
from .output import fail, print_json
from .plant_options import add_plant_options, plant_from_args

POLL_S = 0.5


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="run an experiment file, or report on one",
                       description=__doc__.split("\n\n")[1])  # fmt: skip
    esub = p.add_subparsers(dest="action", required=True)
    run = esub.add_parser("run", help="run an experiment file (TOML or JSON)")
    run.add_argument("file", help="the experiment: conditions or a grid, repeats, order, seed")
    run.add_argument("--server", help="queue it on this vgc serve (URL) instead of here")
    run.add_argument("--token", help="the server's token (or VGC_TOKEN)")
    run.add_argument("--recordings", default="recordings",
                     help="recordings folder of a run here (default ./recordings)")  # fmt: skip
    run.add_argument("--no-wait", action="store_true",
                     help="with --server: print the queued experiment and return")  # fmt: skip
    run.add_argument("--figure", help="also write the condition means with CIs as this PNG")
    run.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_plant_options(run)  # a run here: the simulated plant (a server has its own)
    add_scheduler_option(run, "each trial as a task (its recording comes back here)")
    run.set_defaults(handler=execute_run)
    rep = esub.add_parser("report", help="the summary of an experiment")
    rep.add_argument("experiment", help="its id (on --server, or in ./recordings) or its file")
    rep.add_argument("--server", help="the vgc serve that ran it (URL)")
    rep.add_argument("--token", help="the server's token (or VGC_TOKEN)")
    rep.add_argument("--recordings", default="recordings", help="where to look for an id")
    rep.add_argument("--figure", help="also write the condition means with CIs as this PNG")
    rep.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    rep.set_defaults(handler=execute_report)


def _lab(args: argparse.Namespace):
    import os

    from server.client import Lab

    return Lab(args.server, token=args.token or os.environ.get("VGC_TOKEN"))


def execute_run(args: argparse.Namespace) -> int:
    from server.experiment_models import load_experiment_file
    from vgc_core.errors import VgcError

    try:
        definition = load_experiment_file(args.file)
    except VgcError as err:
        return fail(str(err))
    if args.server:
        if args.scheduler:
            return fail("--scheduler runs a simulated experiment from here; a --server "
                        "runs its experiments itself (give one or the other)")  # fmt: skip
        return _run_on_server(args, definition)
    try:
        plant, dynamics = plant_from_args(args)
        if args.scheduler:
            from .experiment_cluster import run_on_cluster

            state = run_on_cluster(definition, Path(args.recordings), args.scheduler,
                                   plant, dynamics)  # fmt: skip
        else:
            state = _run_here(definition, Path(args.recordings), plant, dynamics)
    except VgcError as err:
        return fail(str(err))
    return _print_report(args, state.to_public())


def _run_here(definition, recordings: Path, plant=None, dynamics=None):
    """Every run in order on a fresh simulator (``plant``, ``dynamics``: the --plant
    options), saving the state after each."""
    from server.experiments import FOLDER, new_state, save_state
    from vgc_core.backends.simulator import Simulator
    from vgc_core.experiment import scores_of
    from vgc_core.trial import run_spec

    state = new_state(f"e-local-{int(time.time())}", definition, simulated=True)
    folder = recordings / FOLDER
    exp = state.experiment
    state.status = "running"
    save_state(folder, state)
    try:
        for rec in state.records:
            cond = exp.conditions[rec.run.condition]
            labels = exp.labels_for(rec.run, state.id)
            rec.status = "running"
            sim = Simulator(plant=plant, dynamics=dynamics)
            result = run_spec(sim, exp.spec_for(rec.run), labels=labels,
                              recordings=recordings if definition.record else None)  # fmt: skip
            d = result.to_dict()
            rec.status, rec.reason, rec.scores = result.status, result.reason, scores_of(d)
            rec.recording = Path(result.recording).name if result.recording else None
            save_state(folder, state)
            sys.stderr.write(f"run {rec.run.index + 1}/{exp.runs}: {cond.label} "
                             f"(repeat {rec.run.repeat + 1}) {result.status}\n")  # fmt: skip
    except KeyboardInterrupt:
        for rec in state.records:
            if rec.status == "running":
                rec.status, rec.reason = "aborted", "stopped by hand (Ctrl-C)"
        state.status = "interrupted"
        state.message = "interrupted by Ctrl-C: `vgc serve` on this folder can resume it"
        save_state(folder, state)
        raise
    state.status, state.message = "completed", "completed"
    save_state(folder, state)
    sys.stderr.write(f"saved {folder / (state.id + '.json')}\n")
    return state


def _run_on_server(args: argparse.Namespace, definition) -> int:
    from server.client import LabError

    with _lab(args) as lab:
        try:
            e = lab.experiment(definition.model_dump(mode="json", exclude_none=True))
            if args.no_wait:
                if args.json:
                    print_json(e)
                else:
                    print(f"queued experiment {e['id']} ({e['runs']} runs)")
                return 0
            e = lab.wait_experiment(e["id"], progress=lambda x: sys.stderr.write(
                f"\r{x['status']}: {x['done']}/{x['runs']} runs"))  # fmt: skip
            sys.stderr.write("\n")
        except LabError as err:
            return fail(str(err))
    return _print_report(args, e)


def execute_report(args: argparse.Namespace) -> int:
    target = Path(args.experiment)
    if not args.server and not target.is_file():
        target = Path(args.recordings) / "experiments" / f"{args.experiment}.json"
    if args.server:
        from server.client import LabError

        with _lab(args) as lab:
            try:
                e = lab.experiment_status(args.experiment)
            except LabError as err:
                return fail(str(err))
    else:
        from server.experiments import read_state

        try:
            e = read_state(target).to_public()
        except FileNotFoundError:
            return fail(f"no experiment {args.experiment!r}: not a file, and no "
                        f"{target} (give --server for one on a server)")  # fmt: skip
        except (OSError, ValueError, KeyError, TypeError) as err:
            return fail(f"{target} is not an experiment file vgc can read: {err}")
    return _print_report(args, e)


def _print_report(args: argparse.Namespace, e: dict) -> int:
    from vgc_core.experiment_report import report_figure_png, report_text

    if getattr(args, "figure", None):
        Path(args.figure).write_bytes(report_figure_png(e["name"], e["summary"]))
    if args.json:
        print_json(e)
    else:
        print(report_text(e["name"], e["status"], e["summary"]))
        if getattr(args, "figure", None):
            print(f"figure: {args.figure}")
    return 0 if e["status"] == "completed" else 1
