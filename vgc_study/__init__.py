"""vgc_study: the reproduction study of the paper (issue 3), run by ``vgc reproduce``.

Responsible for the experiments that set our measurements beside the paper's numbers,
and for the generated report ``docs/reproduction.md`` with its figures. It composes
``vgc_core`` (the model, simulator, controllers, tuner) and adds no science of its own
beyond measuring: overshoot, settling, correlations, percentages.

Every experiment is one module with
``run(quick: bool, figures_dir: pathlib.Path, *, seed: int = 0) -> dict`` returning
``{"title", "markdown", "claims", "figures"}`` (see ``contract.Section``); ``seed`` is
optional (an experiment without randomness may leave it out), and so is a
``"conclusions"`` list of sentences generated from the measured numbers. Figure paths
are relative to ``figures_dir``. The report runs the modules named in ``EXPERIMENTS``
in order: adding an experiment is adding its module and one line here.
"""

from __future__ import annotations

EXPERIMENTS: list[str] = [
    "workspace_maps",  # 1. |Lambda| over the workspace (Fig. 3) and Sec. 3.3's ratios
    "small_moves",  # 2. small moves with fixed PID gains (Sec. 3.3.2, 3.3.3; Figs. 5, 6)
    "tracking",  # 3. line, circle, spiral: PID vs VG (Sec. 4.2, 5.2; Figs. 8, 9, 11)
    "actuators",  # 4. per plant: does S grow with |Lambda|, does tuned VG win?
]
"""Module names under ``vgc_study``, in report order."""

__all__ = ["EXPERIMENTS"]
