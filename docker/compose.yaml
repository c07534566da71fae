# vgc-lab: `vgc serve` in a container. From the repository root:
#     VGC_TOKEN=change-me-please docker compose -f docker/compose.yaml up --build -d
# then the API docs are at http://127.0.0.1:8000/docs. See docker/README.md.
services:
  vgc:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: vgc-lab:latest
    ports:
      # Loopback only: reach it from other machines through an SSH tunnel or a proxy.
      - "127.0.0.1:8000:8000"
    environment:
      # Required (8+ characters): the server binds 0.0.0.0 inside the container.
      VGC_TOKEN: ${VGC_TOKEN:?set VGC_TOKEN (8+ characters) in the environment or docker/.env}
    volumes:
      - recordings:/data/recordings
    # The robot process asks for real-time scheduling (SCHED_FIFO priority 10; the
    # loop's p99 lateness is ~10x tighter with it, docs/performance.md). The image runs
    # as a non-root user, which may do so up to this limit:
    ulimits:
      rtprio: 10
    # The serial backend (--backend serial --serial-port /dev/ttyUSB0 in the command)
    # needs the robot's USB serial port:
    # devices:
    #   - /dev/ttyUSB0:/dev/ttyUSB0
    # group_add:
    #   - dialout
    stop_grace_period: 30s
    restart: unless-stopped

volumes:
  recordings:
