# The robot link with mutual TLS and Zenoh access control, on top of docker-compose.yml.
# Make the certificates and configs once (docs/security.md, "Zenoh"), then:
#
#   docker compose -f docker-compose.yml -f docker-compose.tls.yml up --build -d
#
# ZENOH_CERTS is the host directory of `fusionnav certs` (default ./certs), mounted read-only at
# /certs; its keys must be readable by the image's user (uid 10001). Only tls/ links are
# accepted: the router's port 7447 refuses plain TCP and certificates of any other authority.
version: "3.8"

x-certs: &certs
  - "${ZENOH_CERTS:-./certs}:/certs:ro"

services:
  router:
    command: ["router", "--zenoh-config", "/certs/router.json5", "--listen", "tls/0.0.0.0:7447"]
    volumes: *certs

  service:   # each replica has its own certificate
    environment:
      FUSIONNAV_ZENOH_CONFIG_FILE: /certs/service.json5
      FUSIONNAV_ZENOH_CONNECT: tls/router:7447
    volumes:
      - map-store:/data
      - "${ZENOH_CERTS:-./certs}:/certs:ro"

  service-b:
    environment:
      FUSIONNAV_ZENOH_CONFIG_FILE: /certs/service-b.json5
      FUSIONNAV_ZENOH_CONNECT: tls/router:7447
    volumes:
      - map-store:/data
      - "${ZENOH_CERTS:-./certs}:/certs:ro"

  robot-r1:
    command: ["sim", "--robot-id", "r1", "--map", "/opt/fusionnav/maps/scene2.yaml",
              "--start", "30.5,1.5,2.356", "--zenoh-config", "/certs/r1.json5",
              "--mode", "client"]
    volumes: *certs

  robot-r2:
    command: ["sim", "--robot-id", "r2", "--map", "/opt/fusionnav/maps/scene2.yaml",
              "--start", "1.5,30.5,-0.785", "--zenoh-config", "/certs/r2.json5",
              "--mode", "client"]
    volumes: *certs
