"""Print the default model's answers to the paper's quoted numbers (docs/model.md).

Run: .venv/bin/python examples/model_facts.py   (the test suite runs it too)
"""

from __future__ import annotations

import math

import numpy as np

from vgc_core import (
    CirclePath,
    Geometry,
    LinePath,
    plan_trial,
    sensitivity_norm_batch,
    tip_position,
    velocity_sensitivity,
)

PI = math.pi
PAPER_POINTS = {
    "Point 1 (3.3.2)": ([0, -PI / 64, 0, PI / 60], [-0.0632, 0, 0.8665]),
    "Point 2 (3.3.2)": ([0, -PI / 64, 0, PI / 64], [-0.0406, 0, 0.8669]),
    "Point A (3.3.3)": ([0, -PI / 24, 0, PI / 12], [-0.1068, 0, 0.8496]),
}


def facts() -> dict[str, float]:
    g = Geometry()
    out: dict[str, float] = {}
    print("tip positions (paper vs ours, m):")
    for name, (psi, paper) in PAPER_POINTS.items():
        ours = tip_position(g, psi)
        gap = float(np.linalg.norm(ours - paper))
        out[f"gap {name}"] = gap
        print(
            f"  {name}: paper {paper}, ours {np.round(ours, 4).tolist()}, {gap * 1000:.1f} mm apart"
        )
    s1 = velocity_sensitivity(g, PAPER_POINTS["Point 1 (3.3.2)"][0], "x").norm
    s2 = velocity_sensitivity(g, PAPER_POINTS["Point 2 (3.3.2)"][0], "x").norm
    sx = velocity_sensitivity(g, PAPER_POINTS["Point A (3.3.3)"][0], "x").norm
    sy = velocity_sensitivity(g, PAPER_POINTS["Point A (3.3.3)"][0], "y").norm
    out.update({"A1": s1, "A2": s2, "Ax": sx, "Ay": sy})
    print(f"|Lambda| along X at point 1, 2: {s1:.3f}, {s2:.3f} (paper 16.71, 72.56; "
          f"ratio ours {s2 / s1:.2f}, paper 4.34)")  # fmt: skip
    print(f"|Lambda| at point A along X, Y: {sx:.3f}, {sy:.3f} (paper 71.55, 190.78; "
          f"ratio ours {sy / sx:.2f}, paper 2.67)")  # fmt: skip
    top = [velocity_sensitivity(g, np.zeros(4), d).norm for d in "xyz"]
    out.update({"top x": top[0], "top y": top[1], "top z": top[2]})
    print(
        f"straight arm |Lambda| X, Y, Z: {top[0]:.2f}, {top[1]:.2f}, {top[2]:.2f} "
        "(paper: X, Y >= 120, Z <= 40)"
    )
    line = plan_trial(g, LinePath(), 1000.0, 10.0)
    lam, _ = sensitivity_norm_batch(g, line.config_desired, line.direction)
    change = (lam.max() - lam[0]) / lam.max()
    out.update({"line start": lam[0], "line max": lam.max(), "line end": lam[-1]})
    print(
        f"line: |Lambda| {lam[0]:.2f} at the start, {lam.max():.2f} at most, {lam[-1]:.2f} at "
        f"the end; falls {change * 100:.1f}% from its peak to the start (paper: changes 85.7%)"
    )
    end = line.config_desired[-1]
    print(
        f"line: the minimum-norm plan ends at {np.round(end, 4).tolist()} rad, the paper's "
        f"end is [0, {PI / 24:.4f}, 0, {PI / 24:.4f}]; largest angle on the way "
        f"{np.abs(line.config_desired).max():.3f} rad"
    )
    out["line max angle"] = float(np.abs(line.config_desired).max())
    circle = plan_trial(g, CirclePath(), 1000.0, 10.0)
    clam, _ = sensitivity_norm_batch(g, circle.config_desired, circle.direction)
    out.update({"circle min": clam.min(), "circle max": clam.max()})
    print(f"circle: |Lambda| from {clam.min():.2f} to {clam.max():.2f} along the 80 mm circle")
    return out


if __name__ == "__main__":
    facts()
