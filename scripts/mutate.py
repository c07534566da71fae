"""Plant each curated bug of scripts/mutants.toml in a copy of the checkout, run the
tests that must catch it, and print which were killed and which survived.

Not part of CI: a mutant of a compiled kernel recompiles every kernel (~1-2 min on 2
cores). The copy lives at a fixed place (``--work``), so numba's cache of the unchanged
kernels is reused from one mutant to the next and from one run to the next.

    scripts/mutate                      # every mutant
    scripts/mutate --only security      # mutants whose file or bug contains the word
    scripts/mutate --list               # what would run
    scripts/mutate --markdown FILE      # also write the result table (docs/testing.md)
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTANTS = ROOT / "scripts" / "mutants.toml"
TIMEOUT_S = 900


@dataclass(frozen=True)
class Mutant:
    file: str
    find: str
    replace: str
    bug: str
    tests: tuple[str, ...]


@dataclass
class Outcome:
    mutant: Mutant
    status: str  # killed, survived, timeout
    seconds: float
    evidence: str  # the first failing test, or ""


def load(path: Path = MUTANTS) -> list[Mutant]:
    """The mutants, each checked against the checkout: its text must occur once."""
    mutants = []
    for raw in tomllib.loads(path.read_text())["mutant"]:
        m = Mutant(raw["file"], raw["find"], raw["replace"], raw["bug"], tuple(raw["tests"]))
        count = (ROOT / m.file).read_text().count(m.find)
        if count != 1:
            raise SystemExit(f"mutants.toml: {m.file}: the text for {m.bug!r} occurs {count} "
                             "times (it must occur exactly once; update the mutant)")  # fmt: skip
        mutants.append(m)
    return mutants


def make_copy(work: Path) -> None:
    """The checkout's files (tracked and untracked, not ignored) into ``work``, replacing
    what was there but keeping its caches."""
    ls = ["git", "ls-files", "-co", "--exclude-standard", "-z"]
    listed = subprocess.run(ls, cwd=ROOT, check=True, capture_output=True).stdout.decode()
    names = [name for name in listed.split("\0") if name]
    for top in {name.split("/", 1)[0] for name in names if "/" in name}:
        shutil.rmtree(work / top, ignore_errors=True)  # files removed from the checkout go too
    for name in names:
        src = ROOT / name
        if src.is_file():
            dst = work / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    npm = ROOT / ".cache" / "npm"
    if npm.exists() and not (work / ".cache" / "npm").exists():
        (work / ".cache").mkdir(exist_ok=True)
        (work / ".cache" / "npm").symlink_to(npm)


def environment(work: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(work), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")  # fmt: skip
    env.pop("VGC_FUZZ_RANDOM", None)
    return env


def check_isolated(work: Path) -> None:
    """The copy's packages, not the checkout's editable install, must be the ones run."""
    out = subprocess.run([sys.executable, "-c", "import vgc_core, server; "
                          "print(vgc_core.__file__); print(server.__file__)"],
                         cwd=work, env=environment(work), check=True, capture_output=True,
                         text=True).stdout.split()  # fmt: skip
    if not all(Path(p).is_relative_to(work) for p in out):
        raise SystemExit(f"the copy at {work} imports {out}, not its own packages")


def run_tests(work: Path, tests: tuple[str, ...]) -> tuple[int | None, str]:
    """(pytest's exit code or None on timeout, the first failing test's line)."""
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
           "-o", "addopts=", *tests]  # fmt: skip
    try:
        done = subprocess.run(cmd, cwd=work, env=environment(work), capture_output=True,
                              text=True, timeout=TIMEOUT_S)  # fmt: skip
    except subprocess.TimeoutExpired:
        return None, f"no result in {TIMEOUT_S} s"
    failed = [line for line in done.stdout.splitlines() if line.startswith(("FAILED", "ERROR"))]
    return done.returncode, failed[0] if failed else done.stdout.strip().splitlines()[-1:][0]


def apply(work: Path, m: Mutant) -> str:
    target = work / m.file
    original = target.read_text()
    target.write_text(original.replace(m.find, m.replace, 1))
    return original


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="run the mutants whose file or bug contains this text")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--work", type=Path, default=Path("/tmp/vgc-mutate") / ROOT.name,
                    help="where the copy lives (default %(default)s)")  # fmt: skip
    ap.add_argument("--markdown", type=Path, help="also write the result table to this file")
    args = ap.parse_args()
    mutants = [m for m in load() if not args.only or args.only in m.file or args.only in m.bug]
    if args.list:
        for m in mutants:
            print(f"{m.file:36} {m.bug}")
        return 0
    args.work.mkdir(parents=True, exist_ok=True)
    make_copy(args.work)
    check_isolated(args.work)
    suites = sorted({m.tests for m in mutants})
    print(f"mutate: {len(mutants)} mutants in {args.work}; first the unmutated tests")
    for tests in suites:
        code, line = run_tests(args.work, tests)
        if code != 0:
            print(f"the unmutated tests fail ({' '.join(tests)}): {line}", file=sys.stderr)
            return 2
    outcomes = []
    for i, m in enumerate(mutants, 1):
        original = apply(args.work, m)
        t0 = time.monotonic()
        try:
            code, line = run_tests(args.work, m.tests)
        finally:
            (args.work / m.file).write_text(original)
        took = time.monotonic() - t0
        status = "timeout" if code is None else "survived" if code == 0 else "killed"
        outcomes.append(Outcome(m, status, took, "" if code == 0 else line))
        print(f"[{i}/{len(mutants)}] {status:8} {took:6.0f} s  "
              f"{m.file}: {m.bug}" + (f"\n      {line}" if code else ""), flush=True)  # fmt: skip
    killed = sum(o.status != "survived" for o in outcomes)
    print(f"\nkilled {killed}, survived {len(outcomes) - killed} of {len(outcomes)}")
    for o in outcomes:
        if o.status == "survived":
            print(f"  survived: {o.mutant.file}: {o.mutant.bug}")
    if args.markdown:
        args.markdown.write_text(table(outcomes))
    return 0


def table(outcomes: list[Outcome]) -> str:
    rows = ["| file | bug planted | result | caught by |", "|---|---|---|---|"]
    for o in outcomes:
        evidence = o.evidence.removeprefix("FAILED ").split(" - ")[0] if o.evidence else ""
        rows.append(f"| `{o.mutant.file}` | {o.mutant.bug} | {o.status} | `{evidence}` |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    sys.exit(main())
