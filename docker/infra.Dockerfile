# The scale-out neighbours of the fusionnav image, from Debian's packages on the same base (no
# other registry image needed): `--target postgres` (the shared store) and `--target haproxy`
# (the one HTTP entry in front of the replicas). docker-compose.yml builds both. Package versions
# follow the base's Debian release (DL3008: pinning would break on every security update); the
# users are the packages' own (their uids are assigned at install, DL3066).
ARG BASE_IMAGE=python:3.12-slim

FROM ${BASE_IMAGE} AS postgres
# hadolint ignore=DL3008
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends postgresql \
    && rm -rf /var/lib/apt/lists/* \
    && install -d -o postgres -g postgres -m 0700 /var/lib/fusionnav-db
COPY docker/postgres-entrypoint.sh /usr/local/bin/postgres-entrypoint
# hadolint ignore=DL3066
USER postgres
ENV PGDATA=/var/lib/fusionnav-db/data
VOLUME ["/var/lib/fusionnav-db"]
EXPOSE 5432
HEALTHCHECK --interval=5s --timeout=3s --retries=20 CMD ["pg_isready", "-h", "127.0.0.1", "-U", "fusionnav"]
ENTRYPOINT ["/usr/local/bin/postgres-entrypoint"]

FROM ${BASE_IMAGE} AS haproxy
# hadolint ignore=DL3008
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends haproxy \
    && rm -rf /var/lib/apt/lists/*
COPY docker/haproxy.cfg /etc/haproxy/haproxy.cfg
# hadolint ignore=DL3066
USER haproxy
EXPOSE 8080
ENTRYPOINT ["haproxy", "-W", "-db", "-f", "/etc/haproxy/haproxy.cfg"]
