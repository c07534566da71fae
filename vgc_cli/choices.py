"""The names the command line offers as choices, as plain literals.

Why not import them from vgc_core: importing vgc_core loads numba and the compiled
kernels (~0.5 s), and `vgc --help` or a usage error must answer at once. Each tuple here
mirrors a constant of vgc_core, and tests/cli/test_startup.py fails if one drifts.
"""

from __future__ import annotations

PATH_KINDS = ("step", "line", "circle", "spiral", "waypoints")
"""vgc_core.paths.PATH_KINDS"""
ERROR_SOURCES = ("encoder", "task")
"""vgc_core.controllers.ERROR_SOURCES"""
VG_GAIN_RULES = ("paper", "matched", "explicit")
"""vgc_core.spec.VG_GAIN_RULES"""
GEOMETRY_PRESETS = ("default", "paper-fit")
"""The keys of vgc_core.geometry.GEOMETRY_PRESETS"""
PLANT_KINDS = ("direct", "two_mass")
"""The keys of vgc_core.plants.PLANT_KINDS"""
PLANT_OPTIONS = (
    "backlash_m", "disturbance_hz", "disturbance_n", "encoder_counts_per_m", "force_limit_n",
    "force_per_volt", "friction_n", "motor_damping_ns_per_m", "motor_mass_kg",
    "rod_stiffness_n_per_m", "seed", "stiction_ratio", "tip_noise_m",
)  # fmt: skip
"""Every field of the plant classes (vgc_core.plants), sorted"""
DAMPING_PER = ("coordinate", "platform")
"""vgc_core.dynamics.DAMPING_PER"""
SORT_KEYS = ("start_time", "name", "duration_s", "mean_S", "mean_S_osc", "path_kind",
             "controller", "status", "size_bytes")  # fmt: skip
"""vgc_core.recording.index.SORT_KEYS"""
TRACKERS = ("board", "none", "sim", "ndi")
"""vgc_core.backends.trackers.TRACKER_KINDS"""
RIG_FAULTS = (
    "drop=P, corrupt=P, delay=MS, stall=T, vanish=T, tracker-dropout=T:DURATION, "
    "board-fault=T (P a probability, T seconds after the first motion command)"
)
"""vgc_core.backends.rig.FAULT_HELP"""
