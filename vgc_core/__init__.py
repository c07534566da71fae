"""vgc_core: the science of variable-gain control of a rod-driven continuum robot.

Responsible for the model (geometry, kinematics, sensitivity, dynamics), the plant
models and integrators of the simulator, the PID and VG servo laws, desired paths and
their planning, the fluctuation index, and the one control loop that runs every trial
on any backend. It knows nothing of the web, the command line or serial ports: the
server and the ``vgc`` command compose it.

Conventions: SI units (m, rad, s, V, N); configurations psi = [alpha1, beta1, alpha2,
beta2]; the argument order is (geometry, psi, ...) throughout.
"""

import vgc_core.kernel_cache  # noqa: F401 - first: points numba's cache at this version's folder

from . import defaults
from .backends import Backend, SampleBlock, Simulator
from .backends.base import Sample
from .backends.simulator import batch_scores
from .controllers import Controller, PIDGains, ServoSettings, VGGains, vg_gains
from .dynamics import (
    ArmDynamics,
    dynamics_terms,
    mechanical_energy,
    static_equilibrium,
    static_rod_forces,
)
from .errors import (
    BackendFault,
    InvalidParameter,
    NotARecording,
    RecordingError,
    RecordingWriteError,
    UnknownRecording,
    UnreachablePath,
    VgcError,
)
from .fluctuation import FluctuationMeter, fluctuation_index, oscillation_index, sample_stride
from .geometry import GEOMETRY_PRESETS, Geometry
from .kinematics import (
    arm_frames,
    min_norm_inverse,
    rod_jacobian,
    rod_jacobian_batch,
    rod_lengths,
    rod_lengths_batch,
    rod_polylines,
    rod_velocity,
    tip_jacobian,
    tip_jacobian_batch,
    tip_position,
    tip_position_batch,
)
from .loop import ControlLoop, TrialResult
from .paths import (
    CirclePath,
    LinePath,
    SpiralPath,
    StepPath,
    WaypointPath,
    default_path,
    load_waypoints_csv,
    parse_waypoints_csv,
)
from .planning import Limits, TrialPlan, plan_trial
from .plants import DirectDrive, TwoMassDrive, make_plant
from .sensitivity import (
    Sensitivity,
    WorkspaceMap,
    sensitivity_norm_batch,
    velocity_sensitivity,
    workspace_map,
)
from .spec import TrialSpec
from .trial import TrialRun, run_spec, run_trial, wire_trial

__version__ = "0.1.0"

__all__ = [
    "arm_frames",
    "ArmDynamics",
    "Backend",
    "BackendFault",
    "batch_scores",
    "CirclePath",
    "Controller",
    "ControlLoop",
    "default_path",
    "defaults",
    "DirectDrive",
    "TwoMassDrive",
    "make_plant",
    "dynamics_terms",
    "fluctuation_index",
    "oscillation_index",
    "FluctuationMeter",
    "Geometry",
    "GEOMETRY_PRESETS",
    "InvalidParameter",
    "Limits",
    "LinePath",
    "load_waypoints_csv",
    "mechanical_energy",
    "min_norm_inverse",
    "NotARecording",
    "parse_waypoints_csv",
    "PIDGains",
    "plan_trial",
    "RecordingError",
    "RecordingWriteError",
    "rod_jacobian",
    "rod_jacobian_batch",
    "rod_lengths",
    "rod_lengths_batch",
    "rod_polylines",
    "rod_velocity",
    "run_trial",
    "run_spec",
    "wire_trial",
    "TrialRun",
    "TrialSpec",
    "Sample",
    "sample_stride",
    "SampleBlock",
    "Sensitivity",
    "sensitivity_norm_batch",
    "ServoSettings",
    "Simulator",
    "SpiralPath",
    "static_equilibrium",
    "static_rod_forces",
    "StepPath",
    "tip_jacobian",
    "tip_jacobian_batch",
    "tip_position",
    "tip_position_batch",
    "TrialPlan",
    "TrialResult",
    "UnknownRecording",
    "UnreachablePath",
    "velocity_sensitivity",
    "vg_gains",
    "VgcError",
    "VGGains",
    "WaypointPath",
    "workspace_map",
    "WorkspaceMap",
    "__version__",
]
