# fusionnav service image (docs/deployment.md). Entrypoint `fusionnav` (through
# scripts/docker-entrypoint.sh, which seeds numba's cache), default command `serve`; the same image
# runs `fusionnav router` and `fusionnav sim`. It runs with a read-only root file system and no
# capabilities given a tmpfs on /tmp (docker-compose.yml).
#
#   docker build -t fusionnav .
#   docker build --build-arg BASE_IMAGE=my-python:3.11 -t fusionnav .
#
# A file `build-ca.crt` in the build context (optional) is the CA bundle pip trusts in the
# builder stage (TLS-intercepting proxies); it never reaches the runtime stage.
ARG BASE_IMAGE=python:3.12-slim

# ------------------------------------------------------------------ builder: /opt/venv
FROM ${BASE_IMAGE} AS builder
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PYTHONDONTWRITEBYTECODE=1
WORKDIR /src
RUN python3 -m venv /opt/venv
# Dependencies first, exactly as locked (requirements.lock: versions and hashes, `make lock`),
# in a layer of their own: code edits reuse it.
COPY requirements.lock build-ca.cr[t] ./
RUN if [ -f build-ca.crt ]; then export PIP_CERT=/src/build-ca.crt; fi \
    && /opt/venv/bin/pip install --require-hashes --no-deps -r requirements.lock
# The code: the whole context in one step (.dockerignore lets in only the package sources).
# `pip check` fails the build when pyproject.toml requires a package the lock lacks.
COPY . ./
RUN if [ -f build-ca.crt ]; then export PIP_CERT=/src/build-ca.crt; fi \
    && /opt/venv/bin/pip install --no-deps --no-compile . \
    && /opt/venv/bin/pip check \
    && /opt/venv/bin/python -m compileall -q /opt/venv/lib

# ------------------------------------------------------------------ runtime
# Metadata first: with the vfs storage driver every step after the big layers copies them again.
FROM ${BASE_IMAGE}
# Numba kernels are compiled for this CPU name: "generic" x86-64 makes the cache warmed below valid
# on any host (a host-specific name such as skylake recompiles on the first plan, once per container).
ARG NUMBA_CPU_NAME=generic
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    NUMBA_CPU_NAME=${NUMBA_CPU_NAME} \
    FUSIONNAV_HOST=0.0.0.0 \
    FUSIONNAV_PORT=8080 \
    FUSIONNAV_DATA_DIR=/data \
    FUSIONNAV_ZENOH_MODE=peer \
    FUSIONNAV_ZENOH_LISTEN=tcp/0.0.0.0:7447 \
    FUSIONNAV_ZENOH_CONNECT= \
    FUSIONNAV_ZENOH_REQUIRED=true \
    FUSIONNAV_ZENOH_MULTICAST=false
RUN useradd --system --uid 10001 --user-group --create-home --home-dir /home/fusionnav fusionnav \
    && mkdir -p /data /opt/numba-cache \
    && chown 10001:10001 /data /opt/numba-cache
VOLUME ["/data"]
EXPOSE 8080 7447
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(f\"http://127.0.0.1:{os.environ.get('FUSIONNAV_PORT', '8080')}/healthz\", timeout=2)"]
ENTRYPOINT ["fusionnav-entrypoint"]
CMD ["serve"]
WORKDIR /home/fusionnav
USER 10001:10001
COPY scripts/docker-entrypoint.sh /usr/local/bin/fusionnav-entrypoint
COPY --from=builder /opt/venv /opt/venv
COPY maps /opt/fusionnav/maps
# Warm the numba cache: every kernel the service and the navigator run (service/warmup.py, the
# same warm-up as the service's start-up), with the install path and CPU name of run time, into
# /opt/numba-cache. The entrypoint copies it to NUMBA_CACHE_DIR (on /tmp: numba needs its cache
# directory writable, and the root file system may be read-only), so the first plan and the
# first robot load the kernels instead of compiling them.
RUN NUMBA_CACHE_DIR=/opt/numba-cache python -m service.warmup \
    && test -n "$(find /opt/numba-cache -name '*.nbc')"
