"""vgc_core is the pure core: importing it loads no web, serial or CLI code."""

from __future__ import annotations

import subprocess
import sys


def test_importing_vgc_core_loads_no_web_or_serial_modules():
    code = (
        "import sys, vgc_core\n"
        "bad = [m for m in ('fastapi', 'uvicorn', 'viser', 'serial', 'starlette', 'server',"
        " 'vgc_cli') if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_public_names_are_declared():
    import vgc_core

    for name in vgc_core.__all__:
        assert hasattr(vgc_core, name), name
