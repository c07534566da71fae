"""`pip install` of the wheel ships the dashboard: the wheel is built from this checkout,
installed into a fresh virtual environment outside it, and its `vgc serve` serves `/`
and `/viser/` (before, a wheel had no web files and `/` had no page)."""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
import time
import zipfile
from pathlib import Path

import httpx
import pytest

from tests.server.conftest import free_port

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel of this checkout's tracked files (copied first: setuptools' build/
    folder in the checkout could hold stale files), built once for the module."""
    src = tmp_path_factory.mktemp("src")
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], check=True,
                             capture_output=True).stdout.decode().split("\0")  # fmt: skip
    for name in filter(None, tracked):
        source, target = ROOT / name, src / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_symlink():
            os.symlink(os.readlink(source), target)
        elif source.is_file():
            shutil.copy2(source, target)
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(out), str(src)],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    (wheel,) = out.glob("vgc_lab-*.whl")
    return wheel


def test_the_wheel_holds_every_dashboard_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    web = {p.name for p in (ROOT / "web").iterdir() if p.is_file()}
    assert {f"server/dashboard/{n}" for n in web} <= names, sorted(names)[:20]
    (meta,) = [n for n in names if n.endswith(".dist-info/METADATA")]
    metadata = zipfile.ZipFile(wheel).read(meta).decode()
    assert "License-Expression: MIT" in metadata  # PEP 639, not the deprecated table
    assert any(n.endswith("licenses/LICENSE") for n in names)


def test_an_installed_wheel_serves_the_dashboard_and_the_scene(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   timeout=120)  # fmt: skip
    python = venv / "bin" / "python"
    purelib = Path(subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True).stdout.strip())  # fmt: skip
    # The dependencies from this environment (a path line only: its own .pth files, the
    # editable install of this checkout among them, are not run), the package from the
    # wheel.
    deps = [p for p in (*site.getsitepackages(), sysconfig.get_paths()["purelib"])]
    (purelib / "zz_vgc_test_deps.pth").write_text("\n".join(dict.fromkeys(deps)) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", "--no-index", str(wheel)],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    where = subprocess.run(
        [str(python), "-c", "import server, vgc_core; print(server.__file__, vgc_core.__file__)"],
        check=True, capture_output=True, text=True, cwd=tmp_path).stdout.split()  # fmt: skip
    assert all(Path(w).is_relative_to(venv) for w in where), where  # not the checkout
    port = free_port()
    log = open(tmp_path / "serve.log", "w")  # noqa: SIM115 - read when it fails
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VGC_WEB_DIR")}
    proc = subprocess.Popen([str(venv / "bin" / "vgc"), "serve", "--port", str(port),
                             "--recordings", str(tmp_path / "rec")], cwd=tmp_path, env=env,
                            stdout=log, stderr=subprocess.STDOUT)  # fmt: skip
    log.close()  # the server writes through its own descriptor
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while True:
            try:
                if httpx.get(url + "/api/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert proc.poll() is None and time.monotonic() < deadline, (
                f"vgc serve did not start: {(tmp_path / 'serve.log').read_text()[-3000:]}"
            )
            time.sleep(0.2)
        page = httpx.get(url + "/", timeout=30)
        assert page.status_code == 200 and "<title>vgc-lab</title>" in page.text
        assert httpx.get(url + "/app.js", timeout=30).status_code == 200
        assert httpx.get(url + "/experiments.js", timeout=30).status_code == 200
        scene = httpx.get(url + "/viser/", timeout=30, follow_redirects=True)
        assert scene.status_code == 200 and "<html" in scene.text.lower()
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
