"""An experiment: conditions, each repeated, in a reproducible order, judged together.

A researcher compares controllers by a series, not by one pair of runs: several paths
x controllers x gain presets, each repeated, in randomised order so that drift and
warm-up do not favour one controller, judged by whether a difference survives the
spread between repeats. This module is that series without any server:

* ``Experiment`` — a name, its ``Condition``s (a label and a ``TrialSpec`` each), how
  many ``repeats``, the ``order`` (``randomized`` with a ``seed``, or ``as_listed``)
  and the simulator's ``noise`` (so that repeats differ);
* ``Experiment.schedule()`` — the runs in the order they are to be run;
* ``RunRecord`` — what one run gave (its scores, recording and status);
* ``summarize(experiment, records)`` — per condition the mean and 95 % interval of
  mean S, mean S_osc and RMS error; per pair of conditions that differ only in the
  controller, the reduction of VG against PID with a bootstrap interval and a verdict.

The order is a randomised complete block design: repeat r runs every condition once,
in an order drawn from the seed for that block. Each block then holds one run of each
condition close together in time, so a comparison pairs runs by repeat (a drift shared
by both cancels) and no controller is always first. The simulator's noise is seeded
per repeat, not per run: the conditions of one repeat see the same disturbance and
noise draw (common random numbers), the repeats see different ones.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from .errors import InvalidParameter
from .plants import Noise
from .spec import TrialSpec
from .statistics import mean_ci, reduction

__all__ = [
    "Condition", "Experiment", "ScheduledRun", "RunRecord", "ORDERS", "METRICS",
    "REPEATS_MAX", "RUNS_MAX", "summarize", "repeat_seed", "scores_of",
]  # fmt: skip

ORDERS = ("randomized", "as_listed")
REPEATS_MAX = 100
RUNS_MAX = 2000
"""Most runs one experiment may hold (a week of 5 s trials: a typo guard, not a limit of
the design)."""
METRICS = ("mean_S", "mean_S_osc", "rms_error_m")
"""What the summary gives per condition and compares between controllers."""
_CONTROLLER_FIELDS = ("controller", "kp", "ki", "kd", "k1", "k2", "vg_gains")


@dataclass(frozen=True)
class Condition:
    """One arm of the experiment: a trial spec with a label."""

    label: str
    spec: TrialSpec
    group: str = ""
    """Conditions of one group that differ in the controller are compared with each
    other; a grid sets it to the path and gain preset, a list to the label's
    choice or, by default, to everything in the spec but the controller and gains."""

    def comparison_key(self) -> str:
        if self.group:
            return self.group
        d = {k: v for k, v in self.spec.to_dict().items() if k not in _CONTROLLER_FIELDS}
        return repr(sorted(d.items()))


@dataclass(frozen=True)
class ScheduledRun:
    """One run in the experiment's order."""

    index: int
    """Position in the order (0 first)."""
    repeat: int
    condition: int
    """Index into ``Experiment.conditions``."""
    seed: int | None
    """The simulator noise's seed for this run (None: no noise)."""


@dataclass(frozen=True)
class Experiment:
    """A series of trials to run and judge together (see the module docstring)."""

    name: str
    conditions: tuple[Condition, ...]
    repeats: int = 3
    order: str = "randomized"
    seed: int = 0
    noise: Noise | None = None
    """The simulator's non-idealities for every run (its seed replaced per repeat)."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip() or len(self.name) > 200:
            raise InvalidParameter("name", self.name, "a non-empty name of at most 200 characters")
        if not self.conditions:
            raise InvalidParameter("conditions", [], "at least one condition")
        labels = [c.label for c in self.conditions]
        duplicate = next((lab for lab in labels if labels.count(lab) > 1), None)
        if duplicate is not None:
            raise InvalidParameter("conditions", duplicate, "labels that differ")
        if (
            isinstance(self.repeats, bool)
            or not isinstance(self.repeats, int)
            or not (1 <= self.repeats <= REPEATS_MAX)
        ):
            raise InvalidParameter("repeats", self.repeats, f"an integer from 1 to {REPEATS_MAX}")
        if self.order not in ORDERS:
            raise InvalidParameter("order", self.order, " or ".join(ORDERS))
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, int)
            or not (0 <= self.seed < 2**31)
        ):
            raise InvalidParameter("seed", self.seed, "an integer from 0 to 2**31 - 1")
        runs = self.repeats * len(self.conditions)
        if runs > RUNS_MAX:
            raise InvalidParameter(
                "repeats", self.repeats,
                f"at most {RUNS_MAX} runs in all ({len(self.conditions)} conditions x "
                f"{self.repeats} repeats is {runs})",
            )  # fmt: skip

    @property
    def runs(self) -> int:
        return self.repeats * len(self.conditions)

    @property
    def duration_s(self) -> float:
        """The trial time of all runs together, s (planning and recording not counted)."""
        return self.repeats * sum(c.spec.duration for c in self.conditions)

    def schedule(self) -> list[ScheduledRun]:
        """Every run, in order: repeat blocks, each a permutation of the conditions
        (drawn from the seed when randomised). The same experiment gives the same order."""
        rng = np.random.default_rng(self.seed)
        out: list[ScheduledRun] = []
        n = len(self.conditions)
        for r in range(self.repeats):
            block = rng.permutation(n) if self.order == "randomized" else range(n)
            seed = repeat_seed(self.seed, r) if self.noise is not None else None
            for c in block:
                out.append(ScheduledRun(len(out), r, int(c), seed))
        return out

    def spec_for(self, run: ScheduledRun) -> TrialSpec:
        """The trial spec of ``run``: its condition's, with the repeat's noise."""
        spec = self.conditions[run.condition].spec
        if self.noise is None:
            return spec
        # A noisy experiment seeds every run (schedule); Noise refuses a None seed.
        seed = cast(int, run.seed)
        return dataclasses.replace(spec, noise=dataclasses.replace(self.noise, seed=seed))

    def labels_for(self, run: ScheduledRun, experiment_id: str) -> dict[str, str]:
        """The ``labels`` record of ``run``'s recording (docs/recording-format.md)."""
        labels = {"experiment": experiment_id, "experiment_name": self.name,
                  "condition": self.conditions[run.condition].label,
                  "repeat": str(run.repeat), "run": str(run.index)}  # fmt: skip
        if run.seed is not None:
            labels["noise_seed"] = str(run.seed)
        return labels

    def pairs(self) -> list[tuple[int, int]]:
        """(PID condition, VG condition) index pairs that differ only in the controller."""
        out = []
        for i, a in enumerate(self.conditions):
            for j, b in enumerate(self.conditions):
                if (a.spec.controller, b.spec.controller) == ("pid", "vg") and (
                    a.comparison_key() == b.comparison_key()
                ):
                    out.append((i, j))
        return out

    def to_dict(self) -> dict[str, object]:
        return {
            "name": self.name, "repeats": self.repeats, "order": self.order, "seed": self.seed,
            "noise": None if self.noise is None else self.noise.to_dict(),
            "conditions": [{"label": c.label, "group": c.comparison_key(),
                            "spec": c.spec.to_dict()} for c in self.conditions],
        }  # fmt: skip


def repeat_seed(seed: int, repeat: int) -> int:
    """The noise seed of repeat ``repeat`` (same for all its conditions)."""
    return int(np.random.SeedSequence([seed, repeat]).generate_state(1)[0] % 2**31)


@dataclass
class RunRecord:
    """What one scheduled run gave."""

    run: ScheduledRun
    status: str = "pending"
    """pending, running, then the trial's own status (completed, stopped, aborted,
    rejected) or 'skipped' (the experiment was cancelled before it ran)."""
    trial_id: str | None = None
    recording: str | None = None
    reason: str | None = None
    scores: dict[str, float | None] = field(default_factory=dict)
    """mean_S, mean_S_osc, rms_error_m, max_error_m (None where not finite)."""

    @property
    def done(self) -> bool:
        return self.status not in ("pending", "running")

    def score(self, metric: str) -> float | None:
        """The metric, only for a completed run (a stopped or aborted one scores a
        different, shorter trial, which would bias the comparison)."""
        if self.status != "completed":
            return None
        value = self.scores.get(metric)
        return value if value is not None and math.isfinite(value) else None

    def to_dict(self) -> dict[str, object]:
        return {
            **dataclasses.asdict(self.run), "status": self.status, "trial_id": self.trial_id,
            "recording": self.recording, "reason": self.reason, "scores": dict(self.scores),
        }  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict) -> RunRecord:
        run = ScheduledRun(int(d["index"]), int(d["repeat"]), int(d["condition"]), d["seed"])
        return cls(run, d["status"], d.get("trial_id"), d.get("recording"), d.get("reason"),
                   dict(d.get("scores") or {}))  # fmt: skip


def scores_of(result_dict: dict[str, object]) -> dict[str, float | None]:
    """The scores a run keeps, from a trial result's dict: the metrics, the max error,
    and the mean kp and kd over the trial (how stiff the servo was)."""
    scores = {k: _num(result_dict.get(k)) for k in (*METRICS, "max_error_m")}
    for gain in ("kp", "kd"):
        stats = result_dict.get(gain)
        scores[f"{gain}_mean"] = _num(stats.get("mean")) if isinstance(stats, dict) else None
    return scores


STIFFNESS_RATIO = 1.5
"""A VG/PID pair whose mean kp differ by more than this factor gets a caveat."""


def _kp_ratio(a_recs, b_recs) -> float | None:
    """Mean kp of B's completed runs over A's (None if either has none)."""
    a = [r.score("kp_mean") for r in a_recs if r.score("kp_mean") is not None]
    b = [r.score("kp_mean") for r in b_recs if r.score("kp_mean") is not None]
    if not a or not b or np.mean(a) <= 0:
        return None
    return float(np.mean(b) / np.mean(a))


def _num(value: object) -> float | None:
    if isinstance(value, (int, float)) and math.isfinite(value):
        return float(value)
    return None


def summarize(experiment: Experiment, records: list[RunRecord]) -> dict[str, object]:
    """Per condition: n and mean with 95 % t interval of each metric over its completed
    runs; per PID/VG pair: the reduction of VG against PID, bootstrap 95 % interval,
    paired by repeat, and the verdict sentence (mean S leads)."""
    by_condition: list[dict[int, RunRecord]] = [{} for _ in experiment.conditions]
    for rec in records:
        by_condition[rec.run.condition][rec.run.repeat] = rec
    conditions: list[dict[str, Any]] = []
    for i, cond in enumerate(experiment.conditions):
        recs = by_condition[i]
        stats = {m: mean_ci([r.score(m) for r in recs.values()]).to_dict() for m in METRICS}
        conditions.append({
            "condition": i, "label": cond.label, "controller": cond.spec.controller,
            "path": cond.spec.path, "completed": sum(r.status == "completed" for r in recs.values()),
            "runs": experiment.repeats, **stats,
        })  # fmt: skip
    comparisons: list[dict[str, Any]] = []
    for a, b in experiment.pairs():
        ra, rb = by_condition[a], by_condition[b]
        repeats = range(experiment.repeats)
        entry: dict[str, Any] = {
            "a": a, "b": b, "a_label": experiment.conditions[a].label,
            "b_label": experiment.conditions[b].label,
        }  # fmt: skip
        for m in METRICS:
            red = reduction(
                [ra[r].score(m) if r in ra else None for r in repeats],
                [rb[r].score(m) if r in rb else None for r in repeats],
                paired=True, seed=experiment.seed,
            )  # fmt: skip
            entry[m] = {**red.to_dict(), "verdict": red.sentence("PID", "VG")}
        entry["verdict"] = entry["mean_S"]["verdict"]
        entry["kp_ratio"] = _kp_ratio(ra.values(), rb.values())
        comparisons.append(entry)
    done = sum(r.done for r in records)
    warnings = [
        f"the {c['mean_S']['n']} repeats of {c['label']} gave the same mean S: its interval has "
        "zero width and says nothing about the spread of runs on a real arm (the simulator "
        "without noise is deterministic; give the experiment noise)"
        for c in conditions if c["mean_S"]["n"] >= 2 and c["mean_S"]["sd"] == 0.0
    ]  # fmt: skip
    for p in comparisons:
        ratio = p["kp_ratio"]
        if ratio is not None and not 1 / STIFFNESS_RATIO <= ratio <= STIFFNESS_RATIO:
            warnings.append(
                f"{p['b_label']}'s kp averaged {ratio:.2g} x {p['a_label']}'s: part of this "
                "difference is stiffness, not the variation of VG's gains (the paper's Table 2 "
                "gains do this); the 'matched' gain preset compares like with like"
            )
    return {"runs": experiment.runs, "done": done, "conditions": conditions,
            "comparisons": comparisons, "warnings": warnings}  # fmt: skip
