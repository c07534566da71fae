"""Robot backends behind one small interface (``Backend``).

The simulator runs in-process and is the default. A hardware backend (serial port)
implements the same interface; it lives in its own module so that importing
vgc_core never imports pyserial.
"""

from .base import Backend, SampleBlock
from .simulator import Simulator

__all__ = ["Backend", "SampleBlock", "Simulator"]
