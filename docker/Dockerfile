# vgc-lab server image: `vgc serve` on port 8000, recordings in the /data/recordings volume.
#
# Build from the repository root (the build context must hold pyproject.toml):
#     docker build -f docker/Dockerfile -t vgc-lab .
# Run (inside the container the server binds 0.0.0.0, which vgc serve only allows with a
# token, so VGC_TOKEN (8+ characters) is required; vgc serve reads it from the
# environment, never from its command line, where `ps` would show it; publish the port
# on loopback only):
#     docker run --rm -e VGC_TOKEN=change-me-please -p 127.0.0.1:8000:8000 \
#         -v vgc-recordings:/data/recordings vgc-lab
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/home/vgc/.cache/numba \
    MPLCONFIGDIR=/home/vgc/.cache/matplotlib

# A fixed uid/gid so that bind-mounted recordings folders can be chown'ed to match.
RUN groupadd --gid 1000 vgc \
    && useradd --uid 1000 --gid vgc --create-home --shell /usr/sbin/nologin vgc \
    && mkdir -p /data/recordings \
    && chown vgc:vgc /data/recordings

# Only what the package needs (pyproject's packages, its readme and licence, the
# dashboard), not .venv or recordings; the source is removed once installed, so only
# site-packages is imported.
WORKDIR /tmp/vgc-lab-src
COPY pyproject.toml README.md LICENSE ./
COPY vgc_core ./vgc_core
COPY vgc_cli ./vgc_cli
COPY server ./server
COPY vgc_study ./vgc_study
# The dashboard's static files: server/dashboard links to web/, so they are installed
# with the package and served at / (no VGC_WEB_DIR needed).
COPY web ./web
RUN pip install . && cd / && rm -rf /tmp/vgc-lab-src

USER vgc
WORKDIR /home/vgc
# The physics is compiled with numba on first use (~20 s); do it once here, into the
# image's cache, so that the first trial in a container starts at once.
RUN vgc run --path circle --duration 0.1 --no-record > /dev/null

VOLUME /data/recordings
EXPOSE 8000

# No curl in slim images: the healthcheck is Python's own urllib.
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; r = urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4); sys.exit(0 if r.status == 200 else 1)"]

# `exec` makes vgc serve PID 1, so `docker stop` (SIGTERM) reaches it and a running trial
# is aborted with its recording closed. Without VGC_TOKEN the shell refuses to start.
CMD ["sh", "-c", ": \"${VGC_TOKEN:?is not set: binding 0.0.0.0 needs a token of 8+ characters, e.g. docker run -e VGC_TOKEN=...}\"; exec vgc serve --host 0.0.0.0 --port 8000 --recordings /data/recordings"]
