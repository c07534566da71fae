"""vgc_core is the pure core: importing it loads no web, serial or CLI code."""

from __future__ import annotations

import subprocess
import sys


def _python(code: str) -> str:
    """stdout of ``code`` in a fresh interpreter (nothing imported beforehand)."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_importing_vgc_core_loads_no_web_or_serial_modules():
    code = (
        "import sys, vgc_core\n"
        "bad = [m for m in ('fastapi', 'uvicorn', 'viser', 'serial', 'starlette', 'server',"
        " 'vgc_cli') if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    assert _python(code) == ""


def test_public_names_are_declared():
    import vgc_core

    for name in vgc_core.__all__:
        assert hasattr(vgc_core, name), name


def test_the_serial_backend_and_the_rig_load_pyserial_only_when_a_port_opens():
    code = (
        "import sys\n"
        "import vgc_core.backends.serial_robot, vgc_core.backends.rig, vgc_core.backends.select\n"
        "from vgc_core.backends.select import make_backend\n"
        "make_backend('serial', '/dev/ttyUSB9')\n"
        "print('serial' in sys.modules)\n"
    )
    assert _python(code) == "False"
