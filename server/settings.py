"""Server configuration, built once by `vgc serve` and passed to ``create_app``."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field
from pathlib import Path

from vgc_core import ArmDynamics, InvalidParameter
from vgc_core.backends.trackers import TRACKER_KINDS, load_tracker_config
from vgc_core.plants import Plant

__all__ = ["Settings", "is_loopback"]


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and 'localhost'."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class Settings:
    """What one `vgc serve` process runs with."""

    host: str = "127.0.0.1"
    """Address to bind. Anything but loopback needs a token."""
    port: int = 8000
    backend: str = "sim"
    """'sim' (the default) or 'serial' (the board at ``serial_port``)."""
    serial_port: str | None = None
    """The board's pyserial URL with backend 'serial'."""
    watchdog_ms: int = 50
    reply_timeout_ms: float = 20.0
    rod_speed_limit: float = 0.5
    tracker: str = "board"
    """Where backend 'serial' gets the tip (vgc_core.backends.trackers.TRACKER_KINDS):
    the board's tracker, none (estimated), sim or ndi (on this PC)."""
    tracker_config: str | None = None
    """A JSON file of the tracker's options (sim, ndi), read when the robot starts."""
    recordings: Path = field(default_factory=lambda: Path("recordings"))
    """Folder every trial is recorded into."""
    token: str | None = None
    """When set, every request but reads (GET/HEAD) and the emergency stop must carry it
    (``Authorization: Bearer <token>`` or ``X-VGC-Token``), checked before the body."""
    allowed_hosts: tuple[str, ...] = ()
    """Host names the server answers to beyond the loopback names, the bound address
    and IP literals (``--allowed-host``): anything else is refused (DNS rebinding)."""
    max_body_bytes: int = 2_000_000
    """Largest request body; a larger one is refused with 413 before it is read."""
    body_timeout_s: float = 30.0
    """A request body must arrive completely within this time (408 otherwise)."""
    heartbeat_timeout_s: float = 2.0
    """The robot process aborts a running trial when the server's event loop has sent no
    heartbeat for this long (a deadlocked or stopped web process cannot press stop)."""
    shutdown_grace_s: float = 3.0
    """On SIGTERM/SIGINT the robot stops at once; open connections get this long."""
    telemetry_hz: float = 30.0
    """Default rate of the telemetry WebSocket."""
    scene: bool = True
    """Run the viser 3-D scene (served under /viser/)."""
    plant: Plant | None = None
    """The simulated actuator model (backend 'sim' only; None: the paper's direct drive)."""
    dynamics: ArmDynamics | None = None
    """The simulated arm's dynamics (backend 'sim' only; None: Table 1)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "recordings", Path(self.recordings))
        if not isinstance(self.port, int) or not 0 <= self.port <= 65535:
            raise InvalidParameter("port", self.port, "a TCP port from 0 to 65535")
        if self.backend not in ("sim", "serial"):
            raise InvalidParameter("backend", self.backend, "sim or serial")
        if (self.backend == "serial") != bool(self.serial_port):
            raise InvalidParameter(
                "serial_port", self.serial_port, "a pyserial URL with --backend serial, only then"
            )
        if self.tracker not in TRACKER_KINDS:
            raise InvalidParameter("tracker", self.tracker, " or ".join(TRACKER_KINDS))
        if self.backend != "serial" and (self.tracker != "board" or self.tracker_config):
            raise InvalidParameter("tracker", self.tracker, "board (the default) with "
                                   "--backend sim: the simulator's tip is its own")  # fmt: skip
        # A bad file is refused at start-up, not by the robot process at its first trial.
        load_tracker_config(self.tracker_config, self.tracker)
        if self.backend != "sim" and (self.plant is not None or self.dynamics is not None):
            raise InvalidParameter("plant", self.plant, "a simulated plant only with --backend sim")
        if not isinstance(self.max_body_bytes, int) or self.max_body_bytes < 1000:
            raise InvalidParameter("max_body_bytes", self.max_body_bytes, "at least 1000 bytes")
        for name in ("body_timeout_s", "shutdown_grace_s"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0.1 <= value <= 3600:
                raise InvalidParameter(name, value, "from 0.1 to 3600 s")
        value = self.heartbeat_timeout_s
        if not isinstance(value, int | float) or not 0.5 <= value <= 60:
            raise InvalidParameter("heartbeat_timeout_s", value, "from 0.5 to 60 s")
        for name in self.allowed_hosts:
            if not isinstance(name, str) or not name or any(c in name for c in "/:@ "):
                raise InvalidParameter("allowed_host", name, "a host name such as robot-pc.lab")
        if self.token is not None and len(self.token) < 8:
            raise InvalidParameter("token", "(hidden)", "at least 8 characters")
        if not is_loopback(self.host) and not self.token:
            raise InvalidParameter(
                "host", self.host,
                "a loopback address (127.0.0.1) unless a --token is set: bound to a network "
                "the robot must not be movable by anyone who can reach the port",
            )  # fmt: skip
