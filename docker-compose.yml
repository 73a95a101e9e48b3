# fusionnav on one host: a Zenoh router, the planning service (Zenoh client of the router) and two
# simulated robots on the paper's scene 2. See docs/deployment.md.
#
#   fusionnav token create --name ops --scopes all --file tokens.txt   # prints the token once
#   sudo chown 10001 tokens.txt     # the image's user must read it (or chmod 0644: hashes only)
#   docker compose up --build -d
#   AUTH="Authorization: Bearer <the token>"
#   curl -H "$AUTH" -F file=@maps/scene2.yaml -F image=@maps/scene2.pgm http://127.0.0.1:8080/v1/maps
#   curl -H "$AUTH" -H 'content-type: application/json' \
#        -d '{"map_id": "<id>", "goal": {"x": 1.5, "y": 30.5}}' http://127.0.0.1:8080/v1/robots/r1/navigate
#   curl -H "$AUTH" http://127.0.0.1:8080/v1/robots/r1
#
# The service listens on all interfaces, so it needs API tokens (docs/security.md): it reads the
# token file (name, hash, scopes; no token in clear) from the secret fusionnav_tokens, the host
# file TOKENS_FILE (default ./tokens.txt).
# HTTP_PUBLISH / ZENOH_PUBLISH choose the published host ports (e.g. 127.0.0.1:18080).
# `version` is ignored by docker compose v2 and needed by docker-compose v1 (Debian's package).
version: "3.8"

x-fusionnav: &fusionnav
  image: fusionnav:latest
  build:
    context: .
    args:
      BASE_IMAGE: ${BASE_IMAGE:-python:3.12-slim}
  restart: unless-stopped
  init: true
  # Hardening: nothing writable but /tmp (a tmpfs: numba's cache, see the Dockerfile) and the
  # service's /data volume; no capabilities; set-uid binaries gain nothing.
  read_only: true
  tmpfs:
    - /tmp
  cap_drop: [ALL]
  security_opt:
    - no-new-privileges:true

services:
  router:
    <<: *fusionnav
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "${ZENOH_PUBLISH:-7447}:7447"   # real robots (or their zenoh-bridge-ros2dds) connect here
    healthcheck:
      disable: true          # the image's check is the service's /healthz

  service:
    <<: *fusionnav
    command: ["serve"]
    environment:
      FUSIONNAV_ZENOH_MODE: client
      FUSIONNAV_ZENOH_CONNECT: tcp/router:7447
      FUSIONNAV_ZENOH_LISTEN: ""
      FUSIONNAV_LOG_LEVEL: info
      FUSIONNAV_API_TOKENS_FILE: /run/secrets/fusionnav_tokens
    secrets:
      - fusionnav_tokens
    ports:
      - "${HTTP_PUBLISH:-8080}:8080"
    volumes:
      - map-store:/data
    depends_on:
      - router

  robot-r1:
    <<: *fusionnav
    command: ["sim", "--robot-id", "r1", "--map", "/opt/fusionnav/maps/scene2.yaml",
              "--start", "30.5,1.5,2.356", "--connect", "tcp/router:7447"]
    healthcheck:
      disable: true
    depends_on:
      - router

  robot-r2:
    <<: *fusionnav
    command: ["sim", "--robot-id", "r2", "--map", "/opt/fusionnav/maps/scene2.yaml",
              "--start", "1.5,30.5,-0.785", "--connect", "tcp/router:7447"]
    healthcheck:
      disable: true
    depends_on:
      - router

volumes:
  map-store:

secrets:
  fusionnav_tokens:
    file: ${TOKENS_FILE:-./tokens.txt}
