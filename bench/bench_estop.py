"""Emergency-stop latency under load: the safety issue's target, measured.

For each load (idle, the six loads of tests/server/loads.py, a respawn storm), a fresh
30 s circle trial runs on a real `vgc serve`, the load runs in a process of its own,
and a bare client presses the emergency stop on a new connection. Printed per load,
p50 / p99 / max in ms of:

* ``zeroed`` — connection started -> the robot process had zeroed the outputs (the
  robot process's own CLOCK_MONOTONIC timestamp, in the answer);
* ``answer`` — connection started -> the full answer received;
* ``last sample`` — the request -> the trial's last recorded sample (wall clock; the
  recording must stop no later than the outputs).

Target (issue 12): p99 <= 100 ms under every load on this 2-core machine, and the last
recorded sample no later than 100 ms after the request.

    python bench/bench_estop.py [--stops 10] [--kinds idle,"workspace maps"]
        [--rounds 1] [--diagnose]

``--rounds N`` runs the whole sequence of loads N times on the same server (the lost
stops of issue 12 came after other loads had run). ``--diagnose`` gives a stop 8 s
instead of 30 and, when one is lost, prints the kernel's view of its connection
(``ss -tani``) and every thread's stack in the server and its children (``py-spy dump``,
if py-spy is installed), while the stall is still there.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.conftest import compile_kernels  # noqa: E402
from tests.server.conftest import start_server, stop_server, wait_status  # noqa: E402
from tests.server.loads import LOAD_KINDS, EstopTimeout, estop_raw  # noqa: E402
from vgc_core.recording import Recording  # noqa: E402

TARGET_MS = 100.0


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def _row(name: str, values: list[float]) -> str:
    return (f"{name:>11} p50 {statistics.median(values):7.1f}  p99 {_pct(values, 99):7.1f}  "
            f"max {max(values):7.1f} ms")  # fmt: skip


def _start_trial(c: httpx.Client) -> dict:
    """A 30 s circle, retried while a respawning robot process refuses it (503/409)."""
    deadline = time.monotonic() + 60
    while True:
        r = c.post("/api/trials", json={"path": {"kind": "circle"}, "duration_s": 30})
        if r.status_code == 201 or time.monotonic() > deadline:
            r.raise_for_status()
            return r.json()
        time.sleep(0.1)


class LostStop(Exception):
    """An emergency stop whose answer never came (the worst result this bench can find)."""


def _diagnosis(server, local_port: int | None) -> str:
    """The kernel's view of the lost stop's connection and the server's stacks, now."""
    parts = []
    flt = f"sport = :{local_port} or dport = :{local_port}" if local_port else ""
    ss = subprocess.run(["ss", "-tani", *(["( " + flt + " )"] if flt else [])],
                        capture_output=True, text=True)  # fmt: skip
    parts.append(f"ss -tani {flt}:\n{ss.stdout}{ss.stderr}")
    listen = subprocess.run(["ss", "-tlni", f"( sport = :{server.port} )"],
                            capture_output=True, text=True)  # fmt: skip
    parts.append(f"listening socket:\n{listen.stdout}")
    pyspy = shutil.which("py-spy") or shutil.which("py-spy", path=str(Path(sys.executable).parent))
    if pyspy is None:
        parts.append("(py-spy not installed: no stacks)")
        return "\n".join(parts)
    children = subprocess.run(["pgrep", "-P", str(server.proc.pid)], capture_output=True,
                              text=True).stdout.split()  # fmt: skip
    for pid in [str(server.proc.pid), *children]:
        dump = subprocess.run([pyspy, "dump", "--pid", pid], capture_output=True, text=True)
        parts.append(f"py-spy dump --pid {pid}:\n{dump.stdout}{dump.stderr}")
    return "\n".join(parts)


def _one_stop(server, c: httpx.Client, diagnose: bool) -> tuple[float, float, float]:
    trial = _start_trial(c)
    time.sleep(0.5)
    wall = time.time_ns()
    try:
        sent, answer, answered = estop_raw(server.port, 8.0 if diagnose else 30.0)
    except EstopTimeout as err:
        if diagnose:  # printed at once: the server may not answer anything else now
            print(f"  LOST STOP ({err}); what the kernel and the stacks show now:\n"
                  f"{_diagnosis(server, err.local_port)}", flush=True)  # fmt: skip
        try:
            done = wait_status(c, trial["id"], timeout=60)
        except (httpx.HTTPError, AssertionError) as late:
            raise LostStop(f"{err}; and the server did not answer for the trial's status "
                           f"either ({type(late).__name__}): a stall, not one lost "
                           "connection") from None  # fmt: skip
        landed = done["status"] == "aborted" and done["result"]["reason"] == "emergency stop"
        raise LostStop(
            f"{err}; the trial ended {done['status']} ({done['result']['reason']}): "
            + ("the stop reached the robot process" if landed else "the stop did NOT land")
        ) from None
    done = wait_status(c, trial["id"], timeout=60)
    assert done["status"] == "aborted", done
    if answer["zeroed_ns"] is None and "robot process exited" in done["result"]["reason"]:
        raise LookupError("the storm killed the robot process under the trial first")
    with Recording.open(server.recordings / trial["recording"]) as rec:
        t0 = int(rec.metadata["start_time_ns"])
        last = float(rec.state().t[-1]) if done["result"]["steps"] else 0.0
    zeroed = (answer["zeroed_ns"] - sent) / 1e6 if answer["outputs_zeroed"] else float("inf")
    return zeroed, (answered - sent) / 1e6, (t0 + last * 1e9 - wall) / 1e6


def _storm(server, stop: threading.Event) -> None:
    """Kill the robot process again and again while clients hammer what respawns it."""

    def hammer() -> None:
        with httpx.Client(base_url=server.url, timeout=60) as c:
            while not stop.is_set():
                try:
                    c.get("/api/robot")
                except httpx.HTTPError:
                    time.sleep(0.01)

    threads = [threading.Thread(target=hammer, daemon=True) for _ in range(16)]
    for t in threads:
        t.start()
    while not stop.wait(5.0):
        try:
            pid = httpx.get(server.url + "/api/robot", timeout=30).json()["robot_process"]["pid"]
            os.kill(pid, signal.SIGKILL)
        except (httpx.HTTPError, OSError, KeyError):
            pass
    for t in threads:
        t.join(30)


def measure(
    server, kind: str, stops: int, diagnose: bool = False
) -> tuple[list[float], list[float], list[float], int]:
    load = None
    stop = threading.Event()
    storm = None
    if kind == "respawn storm":
        storm = threading.Thread(target=_storm, args=(server, stop), daemon=True)
        storm.start()
    elif kind != "idle":
        load = subprocess.Popen([sys.executable, "-m", "tests.server.loads", server.url, kind,
                                 "3600"], cwd=ROOT)  # fmt: skip
        time.sleep(2.0)
    zeroed, answered, last = [], [], []
    lost = 0
    try:
        with httpx.Client(base_url=server.url, timeout=30) as c:
            for _ in range(stops):
                try:
                    z, a, s = _one_stop(server, c, diagnose)
                except LostStop as err:
                    lost += 1
                    print(f"  LOST STOP: {err}\n  the server's last output:\n"
                          f"{server.log_tail(30)}", flush=True)  # fmt: skip
                    continue
                except (AssertionError, httpx.HTTPError, KeyError, LookupError) as err:
                    if kind != "respawn storm":
                        raise
                    print(f"  (a stop lost to the storm: {err})", flush=True)
                    continue
                zeroed.append(z)
                answered.append(a)
                last.append(s)
    finally:
        stop.set()
        if load is not None:
            load.kill()
            load.wait()
        if storm is not None:
            storm.join(60)
    return zeroed, answered, last, lost


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--stops", type=int, default=10, help="emergency stops per load")
    p.add_argument("--kinds", default="", help="comma-separated subset of the loads")
    p.add_argument("--rounds", type=int, default=1, help="times to run the whole sequence")
    p.add_argument("--diagnose", action="store_true",
                   help="8 s per stop; on a lost one print ss and py-spy stacks")  # fmt: skip
    args = p.parse_args()
    kinds = ["idle", *LOAD_KINDS, "respawn storm"]
    if args.kinds:
        kinds = [k for k in kinds if k in args.kinds.split(",")]
    print(f"bench_estop: {os.cpu_count()} cores, {args.stops} stops per load, target p99 "
          f"<= {TARGET_MS:.0f} ms", flush=True)  # fmt: skip
    worst = 0.0
    lost_total = 0
    compile_kernels()  # an empty compile cache would outlast start_server's 60 s
    with tempfile.TemporaryDirectory() as tmp:
        server = start_server(Path(tmp))
        failed = True
        try:
            for kind in [k for _ in range(args.rounds) for k in kinds]:
                zeroed, answered, last, lost = measure(server, kind, args.stops, args.diagnose)
                lost_total += lost
                if lost:
                    print(f"{kind}: {lost} of {args.stops} stops LOST (no answer)", flush=True)
                if not zeroed:
                    print(f"{kind}: no stop measured")
                    continue
                worst = max(worst, _pct(zeroed, 99), _pct(last, 99))
                print(f"{kind}:", flush=True)
                for name, values in (("zeroed", zeroed), ("answer", answered),
                                     ("last sample", last)):  # fmt: skip
                    print(_row(name, values), flush=True)
            failed = False
        finally:
            if failed:  # the bench itself broke: the server's side of it
                print(f"the server's last output:\n{server.log_tail(80)}", flush=True)
            stop_server(server)
    ok = worst <= TARGET_MS and lost_total == 0
    print(f"worst p99 {worst:.1f} ms, {lost_total} stops lost: target "
          f"{'met' if ok else 'NOT met'}")  # fmt: skip
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
