#!/bin/sh
# Entrypoint of the fusionnav image: seed numba's cache, then run `fusionnav "$@"`.
#
# Numba insists that its cache directory is writable, even only to read kernels from it (without
# a writable one every `@njit(cache=True)` import fails). The kernels compiled at build time lie
# in /opt/numba-cache, which with a read-only root file system (compose: `read_only: true`) is
# not writable; NUMBA_CACHE_DIR is therefore on /tmp (a tmpfs in compose) and gets a copy of them
# before the service starts (a few MB, milliseconds). A kernel compiled at run time then lands
# there too, and `make docker-check` names it.
set -eu
if [ -n "${NUMBA_CACHE_DIR:-}" ] && [ "$NUMBA_CACHE_DIR" != /opt/numba-cache ]; then
    mkdir -p "$NUMBA_CACHE_DIR" || {
        echo "fusionnav image: NUMBA_CACHE_DIR=$NUMBA_CACHE_DIR is not writable (a read-only root needs a tmpfs on /tmp)" >&2
        exit 1
    }
    if [ -z "$(ls -A "$NUMBA_CACHE_DIR")" ]; then  # empty: a new tmpfs (or a first start)
        cp -R /opt/numba-cache/. "$NUMBA_CACHE_DIR"/
    fi
fi
exec fusionnav "$@"
