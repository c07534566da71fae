"""Tables out of the server: CSV (a header row, SI units in the column names) and
Parquet (through pyarrow, imported only when asked for).

A table here is a dict of equal-length columns, in order; ``experiment_results`` gives
an experiment's one-row-per-trial table and ``recording_samples`` a recording's columns
at full rate.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from vgc_core.experiment import Experiment, RunRecord

__all__ = ["experiment_results", "recording_samples", "to_csv", "to_parquet", "write_table"]

Table = dict[str, list | np.ndarray]


def experiment_results(experiment: Experiment, records: list[RunRecord]) -> Table:
    """One row per scheduled run, in the order they ran."""
    rows = sorted(records, key=lambda r: r.run.index)
    cond = [experiment.conditions[r.run.condition] for r in rows]
    return {
        "run": [r.run.index for r in rows],
        "repeat": [r.run.repeat for r in rows],
        "condition": [r.run.condition for r in rows],
        "label": [c.label for c in cond],
        "group": [c.comparison_key() for c in cond],
        "controller": [c.spec.controller for c in cond],
        "path": [c.spec.path for c in cond],
        "vg_gains": [c.spec.gain_rule or "" for c in cond],
        "error_source": [c.spec.error_source for c in cond],
        "duration_s": [c.spec.duration for c in cond],
        "noise_seed": [r.run.seed for r in rows],
        "status": [r.status for r in rows],
        "reason": [r.reason or "" for r in rows],
        "trial_id": [r.trial_id or "" for r in rows],
        "recording": [r.recording or "" for r in rows],
        "mean_S_m2": [_f(r.scores.get("mean_S")) for r in rows],
        "mean_S_osc_m2": [_f(r.scores.get("mean_S_osc")) for r in rows],
        "rms_error_m": [_f(r.scores.get("rms_error_m")) for r in rows],
        "max_error_m": [_f(r.scores.get("max_error_m")) for r in rows],
    }


_SAMPLE_COLUMNS = {
    "t": ("t", "s", 1), "x_desired": ("x_desired", "m", 3), "x_actual": ("x_actual", "m", 3),
    "rods_desired": ("rods_desired", "m", 6), "rods_actual": ("rods_actual", "m", 6),
    "voltage": ("voltage", "V", 6), "config": ("config", "rad", 4),
    "lambda_vec": ("lambda", "", 3), "lambda_norm": ("lambda_norm", "", 1),
    "kp": ("kp", "", 1), "kd": ("kd", "", 1), "ki": ("ki", "", 1),
    "S": ("S", "m2", 1), "S_osc": ("S_osc", "m2", 1),
}  # fmt: skip
"""Sample columns: (name, SI unit, width). |Lambda| and the gains carry the units the
paper gives them (docs/recording-format.md), so no unit is appended to their names."""


def _column_name(base: str, unit: str, axis: str | None) -> str:
    parts = [base] + ([axis] if axis is not None else []) + ([unit] if unit else [])
    return "_".join(parts)


def recording_samples(block) -> Table:
    """A recording's samples (a SampleBlock) as flat columns: a vector's axes are
    columns of their own (x_actual_x_m, ..., rods_actual_0_m, ...)."""
    out: Table = {}
    for key, (base, unit, width) in _SAMPLE_COLUMNS.items():
        values = np.asarray(getattr(block, key), dtype=float)
        if width == 1:
            out[_column_name(base, unit, None)] = values.reshape(-1)
            continue
        axes = "xyz" if width == 3 else [str(i) for i in range(width)]
        for i in range(width):
            out[_column_name(base, unit, axes[i])] = values[:, i]
    return out


def _f(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None


def to_csv(table: Table) -> bytes:
    """The table as CSV: a header row, then one row per entry (empty cell for none)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(table)
    w.writerow(names)
    columns = [table[n] for n in names]
    for row in zip(*columns, strict=True):
        w.writerow(["" if v is None else (repr(float(v)) if isinstance(v, (float, np.floating))
                                          else v) for v in row])  # fmt: skip
    return buf.getvalue().encode()


def write_table(table: Table, path: str, fmt: str) -> None:
    """Write a (possibly large) table to ``path`` as ``csv`` or ``parquet`` with
    pyarrow's writers (C++: 1.8 million rows in seconds, shortest round-trip floats)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    arrow = pa.table({name: pa.array(np.asarray(col)) for name, col in table.items()})
    if fmt == "csv":
        pcsv.write_csv(arrow, path, pcsv.WriteOptions(quoting_style="none"))
    else:
        pq.write_table(arrow, path, compression="zstd")


def to_parquet(table: Table) -> bytes:
    """The table as a Parquet file (zstd), columns typed by their values."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {name: pa.array(np.asarray(col) if isinstance(col, np.ndarray) else col)
              for name, col in table.items()}  # fmt: skip
    sink = io.BytesIO()
    pq.write_table(pa.table(arrays), sink, compression="zstd")
    return sink.getvalue()
