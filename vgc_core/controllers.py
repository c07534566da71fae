"""The rod servos: fixed-gain PID (Eq. 9) and the variable-gain controller (Eq. 10).

Both act on the rod-length error dl (m, one per rod) and output motor voltages:
u = kp dl + ki int(dl) dt + kd d(dl)/dt, saturated to +-voltage_limit.
The VG controller sets kp = k1 / |Lambda| and kd = k2 |Lambda| at every step, with
|Lambda| (Eq. 8) from the current configuration and the desired moving direction,
clamped to [0.1, 1000] (Eq. 10); ki is fixed.

Choices where the paper is silent (docs/model.md):

* Error source. ``encoder`` (default): dl = l_desired - l_measured, the rod lengths
  from the encoders following the rod lengths of the planned configuration; this is
  the actuator-level servo of the abstract ("an inverse model provides actuator
  positions ... a servo controller at the actuator level") and works with the slow
  tip tracker of the real robot. ``task``: dl = J_lpsi J_xpsi^+ (x_desired - x_measured),
  the tip error mapped through Eq. (4), as Fig. 4's feedback of x_a can also be read.
* The derivative is the backward difference of dl over one control period (zero on
  the first step), as a digital servo computes it.
* The integral is kept in volts (the integral term's output), so it can start at
  the voltages that hold the arm still against gravity and springs ("preload") and
  so that changing ki does not make it jump. Anti-windup by conditional integration:
  a rod's integral stops growing while its output is saturated in the direction the
  error pushes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from .errors import InvalidParameter
from .kinematics import _inverse_apply
from .sensitivity import _sensitivity

__all__ = [
    "PIDGains",
    "VGGains",
    "ServoSettings",
    "Controller",
    "ServoState",
    "vg_gains",
    "LAMBDA_MIN",
    "LAMBDA_MAX",
    "ERROR_SOURCES",
]

LAMBDA_MIN = 0.1
"""Lower clamp of |Lambda| in Eq. (10)."""
LAMBDA_MAX = 1000.0
"""Upper clamp of |Lambda| in Eq. (10)."""
ERROR_SOURCES = ("encoder", "task")

# Packed controller layout
C_KIND = 0  # 0 = PID, 1 = VG
C_A = 1  # kp (PID) or k1 (VG)
C_KI = 2
C_B = 3  # kd (PID) or k2 (VG)
C_LMIN = 4
C_LMAX = 5
C_UMAX = 6
C_SOURCE = 7  # 0 = encoder, 1 = task
C_SIZE = 8

GAIN_MAX = 1e9


def _gain(name: str, value: float) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or not 0 <= value <= GAIN_MAX
    ):
        raise InvalidParameter(name, value, f"a finite number from 0 to {GAIN_MAX:g}")


@dataclass(frozen=True)
class PIDGains:
    """Fixed gains of Eq. (9)."""

    kp: float
    """Proportional gain, V/m."""
    ki: float
    """Integral gain, V/(m s)."""
    kd: float
    """Derivative gain, V/(m/s)."""

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            _gain(name, getattr(self, name))

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class VGGains:
    """Constants of the variable-gain law, Eq. (10)."""

    k1: float
    """kp = k1 / |Lambda|, V/m."""
    ki: float
    """Fixed integral gain, V/(m s)."""
    k2: float
    """kd = k2 |Lambda|, V/(m/s)."""

    def __post_init__(self) -> None:
        for name in ("k1", "ki", "k2"):
            _gain(name, getattr(self, name))

    @classmethod
    def matched_to(cls, pid: PIDGains, lambda_ref: float) -> VGGains:
        """The VG gains that equal ``pid`` where |Lambda| = ``lambda_ref``: k1 = kp
        |Lambda|_ref, k2 = kd / |Lambda|_ref, ki the same. A comparison with ``pid`` then
        differs only by the variation of the gains around that point, not by VG being
        stiffer or softer overall (the paper's k1, k2 equal its PID gains at |Lambda| of
        58-127; this model's |Lambda| is 4-24, so with them VG runs several times stiffer)."""
        if not isinstance(lambda_ref, (int, float)) or not math.isfinite(lambda_ref):
            raise InvalidParameter("lambda_ref", lambda_ref, "a finite |Lambda| > 0")
        lam = min(LAMBDA_MAX, max(LAMBDA_MIN, float(lambda_ref)))  # Eq. (10)'s clamp
        return cls(k1=pid.kp * lam, ki=pid.ki, k2=pid.kd / lam)

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class ServoSettings:
    """What both servos share: output limit, error source, integral handling."""

    voltage_limit_v: float = 24.0
    """Largest |u| sent to a motor, V."""
    error_source: str = "encoder"
    """``encoder`` (rod lengths) or ``task`` (tip error through Eq. 4)."""
    preload_integral: bool = True
    """Start the integral at the voltages that hold the start configuration still."""

    def __post_init__(self) -> None:
        if not isinstance(self.voltage_limit_v, (int, float)) or not (
            math.isfinite(self.voltage_limit_v) and 0 < self.voltage_limit_v <= 1000
        ):
            raise InvalidParameter(
                "voltage_limit_v", self.voltage_limit_v, "a number in (0, 1000] V"
            )
        if self.error_source not in ERROR_SOURCES:
            raise InvalidParameter("error_source", self.error_source, " or ".join(ERROR_SOURCES))

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class Controller:
    """A servo law with its gains: ``Controller(PIDGains(...))`` or ``Controller(VGGains(...))``."""

    gains: PIDGains | VGGains
    settings: ServoSettings = ServoSettings()
    gains_from: dict[str, object] | None = None
    """How the gains were obtained when not given as numbers, e.g. {"rule": "matched",
    "pid": {...}, "lambda_ref": 19.4}: recorded with the trial, so a reader knows."""

    def __post_init__(self) -> None:
        if not isinstance(self.gains, (PIDGains, VGGains)):
            raise InvalidParameter("gains", self.gains, "PIDGains or VGGains")

    @property
    def kind(self) -> str:
        """'pid' or 'vg'."""
        return "vg" if isinstance(self.gains, VGGains) else "pid"

    def packed(self) -> np.ndarray:
        c = np.zeros(C_SIZE)
        if isinstance(self.gains, VGGains):
            c[C_KIND], c[C_A], c[C_B] = 1.0, self.gains.k1, self.gains.k2
        else:
            c[C_KIND], c[C_A], c[C_B] = 0.0, self.gains.kp, self.gains.kd
        c[C_KI] = self.gains.ki
        c[C_LMIN] = LAMBDA_MIN
        c[C_LMAX] = LAMBDA_MAX
        c[C_UMAX] = self.settings.voltage_limit_v
        c[C_SOURCE] = ERROR_SOURCES.index(self.settings.error_source)
        return c

    def to_dict(self) -> dict[str, object]:
        d = {"kind": self.kind, "gains": self.gains.to_dict(), **self.settings.to_dict()}
        if self.gains_from is not None:
            d["gains_from"] = self.gains_from
        return d


class ServoState:
    """The servo's memory between steps: integral output (V), last error, a flag."""

    def __init__(self, preload_volts: np.ndarray | None = None) -> None:
        self.integral = np.zeros(6) if preload_volts is None else np.array(preload_volts, float)
        self.prev_error = np.zeros(6)
        self.flags = np.zeros(1)  # flags[0] = 1 once prev_error holds a real error


def vg_gains(k1: float, k2: float, lambda_norm: float) -> tuple[float, float]:
    """(kp, kd) of Eq. (10) for one |Lambda|, including both clamps."""
    lam = min(LAMBDA_MAX, max(LAMBDA_MIN, lambda_norm))
    return k1 / lam, k2 * lam


@njit(cache=True, inline="always")
def _control_law(c, dt, rods, tip, rod_jac, tip_jac, rods_des, tip_des, direction,
                 integral, prev_error, flags, u_out, lam_out, err_buf):  # fmt: skip
    """One servo step. Returns (|Lambda|, kp, kd); writes u (6) and Lambda (3).

    ``err_buf`` is scratch of length >= 14.
    """
    lam_norm = _sensitivity(tip_jac, rod_jac, direction, lam_out)
    if c[C_KIND] == 1.0:
        lam_c = min(c[C_LMAX], max(c[C_LMIN], lam_norm))
        kp = c[C_A] / lam_c
        kd = c[C_B] * lam_c
    else:
        kp = c[C_A]
        kd = c[C_B]
    ki = c[C_KI]
    umax = c[C_UMAX]
    err = err_buf[0:6]
    if c[C_SOURCE] == 1.0:
        dx = err_buf[6:9]
        for i in range(3):
            dx[i] = tip_des[i] - tip[i]
        dpsi = err_buf[9:13]
        _inverse_apply(tip_jac, dx, dpsi, err_buf[13:14])
        for j in range(6):
            s = 0.0
            for a in range(4):
                s += rod_jac[j, a] * dpsi[a]
            err[j] = s
    else:
        for j in range(6):
            err[j] = rods_des[j] - rods[j]
    have_prev = flags[0] == 1.0
    for j in range(6):
        derr = (err[j] - prev_error[j]) / dt if have_prev else 0.0
        raw = kp * err[j] + integral[j] + kd * derr
        u = min(umax, max(-umax, raw))
        saturated_same_way = raw != u and (err[j] > 0.0) == (raw > 0.0)
        if not saturated_same_way:
            integral[j] += ki * err[j] * dt
        u_out[j] = u
        prev_error[j] = err[j]
    flags[0] = 1.0
    return lam_norm, kp, kd
