"""``make_backend``: the robot backend named on a command line or in the server settings."""

from __future__ import annotations

from ..dynamics import ArmDynamics
from ..errors import InvalidParameter
from ..geometry import Geometry
from ..plants import Plant
from .base import Backend
from .trackers import TRACKER_KINDS

__all__ = ["make_backend", "BACKENDS"]

BACKENDS = ("sim", "serial")


def make_backend(name: str, serial_port: str | None = None, *, watchdog_ms: int = 50,
                 reply_timeout_ms: float = 20.0, rod_speed_limit: float = 0.5,
                 tracker: str = "board", tracker_config: str | None = None,
                 plant: Plant | None = None, dynamics: ArmDynamics | None = None,
                 geometry: Geometry | None = None) -> Backend:  # fmt: skip
    """'sim' (the simulator) or 'serial' (the board at ``serial_port``, any pyserial URL).
    Nothing is opened here: the serial backend connects when a trial prepares.
    ``tracker`` (TRACKER_KINDS) says where the serial backend's tip comes from, with the
    options of the JSON file ``tracker_config`` (sim, ndi). ``plant``, ``dynamics`` and
    ``geometry`` choose the simulated robot's models (sim only)."""
    if tracker not in TRACKER_KINDS:
        raise InvalidParameter("tracker", tracker, " or ".join(TRACKER_KINDS))
    if name == "sim":
        if serial_port:
            raise InvalidParameter("serial_port", serial_port, "only with --backend serial")
        if tracker != "board" or tracker_config is not None:
            raise InvalidParameter("tracker", tracker, "board (the default) with --backend "
                                   "sim: the simulator's tip is its own")  # fmt: skip
        from .simulator import Simulator

        return Simulator(geometry=geometry, dynamics=dynamics, plant=plant)
    if plant is not None or dynamics is not None:
        raise InvalidParameter("plant", plant, "a plant model only with --backend sim")
    if geometry is not None:
        raise InvalidParameter("geometry", geometry, "a geometry preset only with --backend sim")
    if name == "serial":
        if not serial_port:
            raise InvalidParameter(
                "serial_port", serial_port,
                "a pyserial URL with --backend serial (/dev/ttyUSB0, socket://127.0.0.1:PORT)",
            )  # fmt: skip
        from .serial_robot import SerialLimits, SerialRobot  # pyserial only when a port opens
        from .trackers import load_tracker_config

        if not (isinstance(watchdog_ms, int) and 5 <= watchdog_ms <= 5000):
            raise InvalidParameter("watchdog_ms", watchdog_ms, "an integer from 5 to 5000 ms")
        if not 1.0 <= reply_timeout_ms <= 5000.0:
            raise InvalidParameter("reply_timeout_ms", reply_timeout_ms, "from 1 to 5000 ms")
        if not 0.01 <= rod_speed_limit <= 10.0:
            raise InvalidParameter("rod_speed_limit", rod_speed_limit, "from 0.01 to 10 m/s")
        limits = SerialLimits(reply_timeout_s=reply_timeout_ms / 1000.0,
                              rod_speed_m_s=rod_speed_limit)  # fmt: skip
        return SerialRobot(serial_port, limits=limits, watchdog_ms=watchdog_ms, tracker=tracker,
                           tracker_options=load_tracker_config(tracker_config, tracker))  # fmt: skip
    raise InvalidParameter("backend", name, " or ".join(BACKENDS))
