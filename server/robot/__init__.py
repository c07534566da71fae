"""The robot process: the one robot backend, its control loop and the recorder, in a
process of their own.

Why a process: the 1 kHz control loop is Python between compiled steps, and in the web
server's process it would share the interpreter lock with uvicorn, the telemetry fan-out
and the viser scene (with ten viewers that alone pushed the loop's p99 lateness from
0.3 ms to 3 ms; docs/performance.md). Here the loop, the backend (the simulator or the
serial port) and the recorder live in a child that does nothing else; the web process
only sends commands and shows the samples it receives.

* ``messages.py`` — the typed commands and events on the two pipes;
* ``estop.py`` — the emergency-stop channel, apart from both pipes;
* ``handle.py`` — the web side: ``RobotProcess``, the one owner of the child's life;
* ``child.py`` — the child: ``robot_main``, the trial's thread, the outbox.
"""

from .estop import HEARTBEAT_PERIOD_S, EstopAck
from .handle import RobotProcess
from .messages import TrialStarted

__all__ = ["RobotProcess", "TrialStarted", "EstopAck", "HEARTBEAT_PERIOD_S"]
