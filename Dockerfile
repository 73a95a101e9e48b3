# fusionnav service image: see docs/deployment.md.
ARG BASE_IMAGE=python:3.12-slim

# ---------------------------------------------------------------- builder: venv with the deps
FROM ${BASE_IMAGE} AS builder
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PYTHONDONTWRITEBYTECODE=1
WORKDIR /src
RUN python3 -m venv /opt/venv
COPY pyproject.toml README.md ./
# Dependencies only (read from pyproject), in a layer of their own: code edits do not reinstall them.
RUN python3 -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" > requirements.txt \
    && /opt/venv/bin/pip install -r requirements.txt
COPY schemas ./schemas
COPY service ./service
COPY client ./client
RUN /opt/venv/bin/pip install --no-deps .

# ---------------------------------------------------------------- runtime
FROM ${BASE_IMAGE}
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/opt/numba-cache \
    FUSIONNAV_HOST=0.0.0.0 \
    FUSIONNAV_PORT=8080 \
    FUSIONNAV_DATA_DIR=/data
RUN useradd --system --uid 10001 --create-home --home-dir /home/fusionnav fusionnav \
    && mkdir -p /data /opt/numba-cache \
    && chown fusionnav:fusionnav /data /opt/numba-cache
COPY --from=builder /opt/venv /opt/venv
USER 10001:10001
WORKDIR /home/fusionnav
VOLUME ["/data"]
EXPOSE 8080 7447
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(f\"http://127.0.0.1:{os.environ.get('FUSIONNAV_PORT', '8080')}/healthz\", timeout=2)"]
ENTRYPOINT ["fusionnav"]
CMD ["serve"]
