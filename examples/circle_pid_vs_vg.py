"""PID then VG on the paper's 80 mm circle, through a running `vgc serve`, and the comparison.

    vgc serve &                                   # in another terminal
    python examples/circle_pid_vs_vg.py           # --url, --token, --duration (s)

Prints one line per trial and the mean-S reduction of VG against PID as the server's
/api/compare computes it (the paper reports the reduction of the fluctuation index S).
Exit codes: 0 done, 1 a trial did not complete or the server refused, 2 server unreachable.
"""

from __future__ import annotations

import argparse
import sys

from server.client import Lab, LabError


def _fmt(value: float | None, scale: float = 1.0) -> str:
    return "n/a" if value is None else f"{value * scale:.4g}"


def run(lab: Lab, duration_s: float) -> int:
    lab.health()  # fail early, with the URL in the message, before anything moves
    done: dict[str, dict] = {}
    for controller in ("pid", "vg"):
        trial = lab.start_trial(path="circle", controller=controller, duration_s=duration_s)
        try:
            trial = lab.wait(trial["id"], timeout=2 * duration_s + 60)
        except BaseException:
            lab.estop()  # Ctrl-C or a timeout must not leave the robot moving
            raise
        r = trial["result"] or {}
        print(f"{controller.upper():3}  {trial['id']}  {trial['status']:9}  "
              f"mean S {_fmt(r.get('mean_S'))}  rms error {_fmt(r.get('rms_error_m'), 1e3)} mm"
              f"  recording {trial['recording']}", flush=True)  # fmt: skip
        if trial["status"] != "completed":
            print(f"error: the {controller} trial ended {trial['status']}: "
                  f"{r.get('reason', 'no reason given')}", file=sys.stderr)  # fmt: skip
            return 1
        done[controller] = trial
    cmp = lab.compare(done["pid"]["recording"], done["vg"]["recording"])
    print(f"mean-S reduction of VG vs PID: {cmp['mean_S_reduction_percent']:.2f} %")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", default="http://127.0.0.1:8000", help="the vgc serve URL")
    p.add_argument("--token", default=None, help="the server's --token, if it has one")
    p.add_argument("--duration", type=float, default=10.0, help="trial length, s (default 10)")
    args = p.parse_args(argv)
    try:
        with Lab(args.url, token=args.token) as lab:
            return run(lab, args.duration)
    except LabError as err:
        if err.status == 0:
            print(f"error: the vgc-lab server is not reachable at {args.url}; start it with "
                  f"`vgc serve` or pass --url ({err})", file=sys.stderr)  # fmt: skip
            return 2
        print(f"error: the server refused: {err.message} ({err.code})", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
