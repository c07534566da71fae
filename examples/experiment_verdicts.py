"""An experiment through a running `vgc serve`: 2 paths x 2 controllers x 5 repeats, in
randomised order, and the verdict for each path.

    vgc serve &                                   # in another terminal
    python examples/experiment_verdicts.py        # --url, --token, --duration (s), --preset

Uses VG gains matched to the PID (``--preset matched``, the default: VG then equals the
PID on average and differs only by the variation of its gains, the like-for-like
comparison; ``paper`` uses Table 2's gains, which make VG stiffer). Prints one line per
condition (mean S with its 95 % interval) and one verdict per path.
Exit codes: 0 done, 1 the experiment did not complete or the server refused, 2 server
unreachable.
"""

from __future__ import annotations

import argparse
import sys

from server.client import Lab, LabError


def _g(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def run(lab: Lab, duration_s: float, preset: str, repeats: int) -> int:
    lab.health()  # fail early, with the URL in the message, before anything moves
    grid = {"paths": ["circle", "line"], "controllers": ["pid", "vg"],
            "gain_presets": [preset], "duration_s": duration_s}  # fmt: skip
    e = lab.experiment("example: paths x controllers", grid=grid, repeats=repeats, seed=1)
    try:
        e = lab.wait(e["id"], timeout=e["runs"] * (duration_s + 30))
    except BaseException:
        lab.cancel_experiment(e["id"])  # Ctrl-C or a timeout must not leave it running
        raise
    if e["status"] != "completed":
        print(f"error: the experiment ended {e['status']}: {e['message']}", file=sys.stderr)
        return 1
    for c in e["summary"]["conditions"]:
        s = c["mean_S"]
        low, high = s["ci95"]
        print(f"{c['label']:<20} n={s['n']}  mean S {_g(s['mean'])} m^2 [{_g(low)}, {_g(high)}]")
    for p in e["summary"]["comparisons"]:
        print(f"{p['b_label']} vs {p['a_label']}: {p['verdict']}")
    for w in e["summary"]["warnings"]:
        print(f"warning: {w}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", default="http://127.0.0.1:8000", help="the vgc serve URL")
    p.add_argument("--token", default=None, help="the server's --token, if it has one")
    p.add_argument("--duration", type=float, default=5.0, help="trial length, s (default 5)")
    p.add_argument("--preset", choices=("matched", "paper"), default="matched",
                   help="VG's gains (default matched)")  # fmt: skip
    p.add_argument("--repeats", type=int, default=5, help="repeats per condition (default 5)")
    args = p.parse_args(argv)
    try:
        with Lab(args.url, token=args.token) as lab:
            return run(lab, args.duration, args.preset, args.repeats)
    except LabError as err:
        if err.status == 0:
            print(f"error: the vgc-lab server is not reachable at {args.url}; start it with "
                  f"`vgc serve` or pass --url ({err})", file=sys.stderr)  # fmt: skip
            return 2
        print(f"error: the server refused: {err.message} ({err.code})", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
