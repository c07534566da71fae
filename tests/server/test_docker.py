"""docker/Dockerfile and docker/compose.yaml, read and checked without a Docker engine.

The files are parsed here (a Dockerfile reader and a YAML subset reader, no new
dependency); the parts that are shell or Python (the command, the healthcheck) are run
for real against stubs and a loopback server. Where a Docker engine answers, the image
is also built.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import stat
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tests.server.conftest import free_port
from vgc_cli.main import build_parser

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"


# -- readers ---------------------------------------------------------------------------
def dockerfile(text: str) -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) in order, continuation lines joined, comments dropped."""
    out: list[tuple[str, str]] = []
    pending = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not pending and (not line or line.startswith("#")):
            continue
        if pending and line.startswith("#"):
            continue  # comment lines inside a continuation are ignored by Docker too
        if line.endswith("\\"):
            pending += line[:-1].strip() + " "
            continue
        full = (pending + line).strip()
        pending = ""
        instruction, _, args = full.partition(" ")
        out.append((instruction.upper(), args.strip()))
    assert not pending, "the Dockerfile ends inside a continuation line"
    return out


def one(instructions: list[tuple[str, str]], name: str) -> str:
    found = [args for inst, args in instructions if inst == name]
    assert len(found) == 1, f"expected exactly one {name}, found {found}"
    return found[0]


def exec_form(args: str) -> list[str]:
    assert args.startswith("["), f"not the exec (JSON) form: {args}"
    return json.loads(args)


def _uncomment(line: str) -> str:
    quote = None
    for i, ch in enumerate(line):
        if ch in "\"'" and quote in (None, ch):
            quote = None if quote else ch
        elif ch == "#" and quote is None and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip()
        # fall through: any other character
    return line.rstrip()


def _scalar(text: str) -> str | None:
    text = text.strip()
    if not text:
        return None
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "\"'":
        return text[1:-1]
    return text


def yaml_subset(text: str) -> object:
    """Block mappings and sequences of scalars: the YAML compose.yaml is written in."""
    lines = []
    for raw in text.splitlines():
        body = _uncomment(raw)
        if body.strip():
            assert "\t" not in body[: len(body) - len(body.lstrip())], "tabs in indentation"
            lines.append((len(body) - len(body.lstrip()), body.strip()))

    def block(i: int, indent: int) -> tuple[object, int]:
        if lines[i][1].startswith("- "):
            items = []
            while i < len(lines) and lines[i][0] == indent and lines[i][1].startswith("- "):
                items.append(_scalar(lines[i][1][2:]))
                i += 1
            return items, i
        mapping: dict[str, object] = {}
        while i < len(lines) and lines[i][0] == indent:
            key, sep, rest = lines[i][1].partition(":")
            assert sep and (not rest or rest[0] == " "), f"not 'key: value': {lines[i][1]}"
            i += 1
            if rest.strip():
                mapping[key.strip()] = _scalar(rest)
            elif i < len(lines) and lines[i][0] > indent:
                mapping[key.strip()], i = block(i, lines[i][0])
            else:
                mapping[key.strip()] = None
        return mapping, i

    data, end = block(0, lines[0][0])
    assert end == len(lines), f"cannot read compose.yaml from: {lines[end][1]}"
    return data


def test_the_yaml_reader_reads_what_it_claims():
    text = 'a:\n  b: "x: y"  # note\n  c:\n    - 1\n    - "#2"\nd: \ne: \'q\'\n'
    assert yaml_subset(text) == {"a": {"b": "x: y", "c": ["1", "#2"]}, "d": None, "e": "q"}


# -- the Dockerfile --------------------------------------------------------------------
DOCKERFILE = (DOCKER / "Dockerfile").read_text(encoding="utf-8")
STEPS = dockerfile(DOCKERFILE)


def test_dockerfile_base_user_volume_and_port():
    assert one(STEPS, "FROM") == "python:3.11-slim"
    users = [args for inst, args in STEPS if inst == "USER"]
    assert users and users[-1] not in ("root", "0") and users[-1].split(":")[0] == "vgc"
    created = " ".join(args for inst, args in STEPS if inst == "RUN")
    assert re.search(r"useradd\b[^&]*\bvgc\b", created), "the vgc user is never created"
    names = [inst for inst, _ in STEPS]
    assert names.index("USER") < names.index("CMD") and names.index("USER") > max(
        i for i, n in enumerate(names) if n == "COPY"
    ), "USER must come after the install and before the command"
    volume = one(STEPS, "VOLUME")
    assert volume.strip('[]"') == "/data/recordings"
    assert "chown vgc:vgc /data/recordings" in created, "the volume must be writable by vgc"
    assert one(STEPS, "EXPOSE") == "8000"


def test_dockerfile_installs_the_project_with_pip_from_files_that_exist():
    runs = [args for inst, args in STEPS if inst == "RUN"]
    assert any(re.search(r"\bpip install \.(\s|$)", r) for r in runs)
    copied = []
    for inst, args in STEPS:
        if inst == "COPY":
            *sources, _dest = shlex.split(args)
            copied += sources
    for src in copied:
        assert (ROOT / src).exists(), f"COPY {src}: no such file in the build context"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    packages = [p.rstrip("*") for p in project["tool"]["setuptools"]["packages"]["find"]["include"]]
    for needed in ["pyproject.toml", project["project"]["readme"], *packages]:
        assert needed in copied, f"{needed} is needed by `pip install .` but not copied"


def _healthcheck_code() -> str:
    args = one(STEPS, "HEALTHCHECK")
    opts, _, cmd = args.partition("CMD ")
    assert "--interval=" in opts and "--timeout=" in opts
    argv = exec_form(cmd.strip())
    assert argv[:2] == ["python", "-c"] and "curl" not in argv[2]
    code = argv[2]
    assert "urllib" in code and "'http://127.0.0.1:8000/api/health'" in code
    return code


def test_the_healthcheck_passes_on_a_healthy_server_and_fails_without_one(server):
    code = _healthcheck_code()
    ok = subprocess.run([sys.executable, "-c", code.replace(":8000/", f":{server.port}/")],
                        capture_output=True, text=True, timeout=30)  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    closed = code.replace(":8000/", f":{free_port()}/")
    down = subprocess.run([sys.executable, "-c", closed], capture_output=True, timeout=30)
    assert down.returncode != 0


def _command() -> str:
    argv = exec_form(one(STEPS, "CMD"))
    assert argv[:2] == ["sh", "-c"] and len(argv) == 3
    return argv[2]


def _run_command(tmp_path: Path, env_token: str | None) -> subprocess.CompletedProcess:
    """Run the image's CMD with a stub `vgc` first on PATH that prints its arguments."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    stub = bin_dir / "vgc"
    stub.write_text(f"#!{sys.executable}\nimport json, sys\nprint(json.dumps(sys.argv[1:]))\n")
    stub.chmod(stub.stat().st_mode | stat.S_IXUSR)
    env = {k: v for k, v in os.environ.items() if k != "VGC_TOKEN"}
    env["PATH"] = f"{bin_dir}{os.pathsep}{env['PATH']}"
    if env_token is not None:
        env["VGC_TOKEN"] = env_token
    return subprocess.run([shutil.which("sh") or "/bin/sh", "-c", _command()], env=env,
                          capture_output=True, text=True, timeout=30)  # fmt: skip


def test_the_command_runs_vgc_serve_with_the_token_from_vgc_token(tmp_path, monkeypatch):
    token = "s3cret  token * $(echo x) 'q'"  # never split, globbed or put on a command line
    out = _run_command(tmp_path, token)
    assert out.returncode == 0, out.stderr
    argv = json.loads(out.stdout)
    expected = ["serve", "--host", "0.0.0.0", "--port", "8000", "--recordings",
                "/data/recordings"]  # fmt: skip
    assert argv == expected and token not in " ".join(argv)  # `ps` would show it
    args = build_parser().parse_args(argv)  # the flags are vgc serve's own
    assert (args.command, args.host, args.port) == ("serve", "0.0.0.0", 8000)
    assert args.recordings == one(STEPS, "VOLUME").strip('[]"')
    from vgc_cli.serve import _token

    monkeypatch.setenv("VGC_TOKEN", token)
    assert _token(args) == token  # vgc serve takes it from the environment


def test_the_command_refuses_to_start_without_vgc_token(tmp_path):
    for token in (None, ""):
        out = _run_command(tmp_path, token)
        assert out.returncode != 0 and out.stdout == "", "vgc serve was started without a token"
        assert "VGC_TOKEN" in out.stderr and "token" in out.stderr.split("VGC_TOKEN", 1)[1]


def test_the_image_builds_where_a_docker_engine_answers():
    """Docker is optional on a dev machine: without an engine, the parsed content above is
    what is checked; with one, the image must also build and run as the vgc user."""
    docker = shutil.which("docker")
    engine = docker is not None and subprocess.run([docker, "info"], capture_output=True,
                                                   timeout=60).returncode == 0  # fmt: skip
    steps = [inst for inst, _ in STEPS]
    assert steps[0] == "FROM" and steps[-1] == "CMD" and "HEALTHCHECK" in steps
    if not engine:
        pytest.skip("no Docker engine answers on this machine: the image was not built "
                    "(its files are checked by the other tests of this module)")  # fmt: skip
    tag = "vgc-lab:test"
    build = subprocess.run([docker, "build", "-f", str(DOCKER / "Dockerfile"), "-t", tag,
                            str(ROOT)], capture_output=True, text=True, timeout=1800)  # fmt: skip
    assert build.returncode == 0, build.stderr[-3000:]
    who = subprocess.run([docker, "run", "--rm", tag, "id", "-un"], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert who.stdout.strip() == "vgc"


# -- compose.yaml ----------------------------------------------------------------------
COMPOSE_TEXT = (DOCKER / "compose.yaml").read_text(encoding="utf-8")
COMPOSE = yaml_subset(COMPOSE_TEXT)


def _service() -> dict:
    services = COMPOSE["services"]
    assert len(services) == 1
    return next(iter(services.values()))


def test_compose_builds_this_dockerfile_and_binds_loopback_only():
    svc = _service()
    build = svc["build"]
    assert (DOCKER / build["context"] / build["dockerfile"]).resolve() == DOCKER / "Dockerfile"
    assert (DOCKER / build["context"] / "pyproject.toml").is_file()
    assert svc["ports"] == ["127.0.0.1:8000:8000"]
    host_ip, _, container = svc["ports"][0].rpartition(":")
    assert host_ip.split(":")[0] == "127.0.0.1" and container == one(STEPS, "EXPOSE")


def test_compose_mounts_the_recordings_volume_and_passes_the_token():
    svc = _service()
    volume, target = svc["volumes"][0].split(":", 1)
    assert target == one(STEPS, "VOLUME").strip('[]"')
    assert volume in COMPOSE["volumes"], "a named volume must be declared at the top level"
    token = svc["environment"]["VGC_TOKEN"]
    assert re.fullmatch(r"\$\{VGC_TOKEN(:?\?.+)?\}", token), token
    assert "VGC_TOKEN" in _command()


def test_compose_has_the_serial_device_passthrough_commented_out():
    svc = _service()
    assert "devices" not in svc, "a device that may not exist on the host: keep it commented"
    lines = [line.strip() for line in COMPOSE_TEXT.splitlines()]
    at = lines.index("# devices:")
    assert re.fullmatch(r"#\s+- /dev/ttyUSB0:/dev/ttyUSB0", lines[at + 1]), lines[at + 1]


def test_compose_lets_the_robot_process_ask_for_real_time_scheduling():
    # server/robot/child.py asks for SCHED_FIFO priority 10; a non-root user may
    # only if RLIMIT_RTPRIO allows it.
    assert int(_service()["ulimits"]["rtprio"]) >= 10
    assert one(STEPS, "USER") not in ("root", "0")
