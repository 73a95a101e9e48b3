# fusionnav service image (docs/deployment.md). Entrypoint `fusionnav`, default command `serve`;
# the same image runs `fusionnav router` and `fusionnav sim`.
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
# Dependencies first, read from pyproject, in a layer of their own: code edits reuse it.
COPY pyproject.toml build-ca.cr[t] ./
RUN if [ -f build-ca.crt ]; then export PIP_CERT=/src/build-ca.crt; fi \
    && python3 -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" > requirements.txt \
    && /opt/venv/bin/pip install -r requirements.txt
# The code: the whole context in one step (.dockerignore lets in only the package sources).
COPY . ./
RUN if [ -f build-ca.crt ]; then export PIP_CERT=/src/build-ca.crt; fi \
    && /opt/venv/bin/pip install --no-deps --no-compile . \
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
    NUMBA_CACHE_DIR=/opt/numba-cache \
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
ENTRYPOINT ["fusionnav"]
CMD ["serve"]
WORKDIR /home/fusionnav
USER 10001:10001
COPY --from=builder /opt/venv /opt/venv
COPY maps /opt/fusionnav/maps
# Warm the numba cache: both planners on the shipped scene (same install path and CPU name as at
# run time, so the kernels load from the cache instead of compiling on the first request).
RUN python -c "from service.core import load_map, plan; g = load_map('/opt/fusionnav/maps/scene2.yaml'); [plan(g, (30.5, 1.5), (1.5, 30.5), planner=p) for p in ('astar', 'improved_astar')]" \
    && test -n "$(find /opt/numba-cache -name '*.nbc')"
