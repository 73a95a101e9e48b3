# fusionnav on one host: a Zenoh router, two planning service replicas (Zenoh clients of the
# router) on a PostgreSQL store behind an HAProxy entry, and two simulated robots on the paper's
# scene 2. See docs/deployment.md.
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
# The replicas listen on all interfaces, so they need API tokens (docs/security.md): they read
# the token file (name, hash, scopes; no token in clear) from the secret fusionnav_tokens, the
# host file TOKENS_FILE (default ./tokens.txt).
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

  # Two service replicas on one PostgreSQL store (scale-out, docs/deployment.md): any replica
  # answers any request, each robot has one controller (a lease), a replica's robots fail over
  # to the other. Only the load balancer `lb` publishes HTTP. Add a replica: copy `service-b`
  # with a new FUSIONNAV_REPLICA_ID and add its `server` line to docker/haproxy.cfg.
  service:
    <<: *fusionnav
    command: ["serve"]
    environment: &replica-env
      FUSIONNAV_ZENOH_MODE: client
      FUSIONNAV_ZENOH_CONNECT: tcp/router:7447
      FUSIONNAV_ZENOH_LISTEN: ""
      FUSIONNAV_LOG_LEVEL: info
      FUSIONNAV_STORE: postgres
      FUSIONNAV_DATABASE_URL: postgresql://fusionnav:${POSTGRES_PASSWORD:-fusionnav}@db:5432/fusionnav
      FUSIONNAV_REPLICA_ID: svc-a
      FUSIONNAV_API_TOKENS_FILE: /run/secrets/fusionnav_tokens
    secrets:
      - fusionnav_tokens
    volumes:
      - map-store:/data
    depends_on:   # a replica exits (1) while the database is not up yet; `restart` retries
      - router
      - db

  service-b:
    <<: *fusionnav
    command: ["serve"]
    environment:
      <<: *replica-env
      FUSIONNAV_REPLICA_ID: svc-b
    secrets:
      - fusionnav_tokens
    volumes:
      - map-store:/data
    depends_on:
      - router
      - db

  db:   # PostgreSQL from Debian's package on the same base image (docker/infra.Dockerfile)
    <<: *fusionnav
    image: fusionnav-postgres:latest
    build:
      context: .
      dockerfile: docker/infra.Dockerfile
      target: postgres
      args:
        BASE_IMAGE: ${BASE_IMAGE:-python:3.12-slim}
    environment:
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-fusionnav}
    volumes:
      - db-data:/var/lib/fusionnav-db

  lb:   # the one HTTP entry: HAProxy from Debian's package, round robin over the ready replicas
    <<: *fusionnav
    image: fusionnav-haproxy:latest
    build:
      context: .
      dockerfile: docker/infra.Dockerfile
      target: haproxy
      args:
        BASE_IMAGE: ${BASE_IMAGE:-python:3.12-slim}
    ports:
      - "${HTTP_PUBLISH:-8080}:8080"
    healthcheck:
      disable: true
    depends_on:
      - service
      - service-b

  robot-r1:
    <<: *fusionnav
    command: ["sim", "--robot-id", "r1", "--map", "/opt/fusionnav/maps/scene2.yaml",
              "--start", "30.5,1.5,2.356", "--connect", "tcp/router:7447", "--mode", "client"]
    healthcheck:
      disable: true
    depends_on:
      - router

  robot-r2:
    <<: *fusionnav
    command: ["sim", "--robot-id", "r2", "--map", "/opt/fusionnav/maps/scene2.yaml",
              "--start", "1.5,30.5,-0.785", "--connect", "tcp/router:7447", "--mode", "client"]
    healthcheck:
      disable: true
    depends_on:
      - router

volumes:
  map-store:
  db-data:

secrets:
  fusionnav_tokens:
    file: ${TOKENS_FILE:-./tokens.txt}
