#!/usr/bin/env bash
# `make docker-check`: build the image and really run it. A Zenoh router and the service run in
# containers on the host network, bound to loopback on free ports, as compose runs them: read-only
# root file system, a tmpfs on /tmp, all capabilities dropped, no new privileges, an API token
# file (made with `fusionnav token create`) mounted read-only. The check waits for the image's
# HEALTHCHECK, checks that hardening and the token (401 without it), uploads the shipped map,
# plans with both planners, runs `fusionnav sim` on the host against the router and navigates the
# robot to a goal through the service; after the plans and after the navigation it checks that
# no numba kernel was compiled at run time (all came from the cache warmed at build time by
# service/warmup.py) and names any that was. Then `docker stop` must end the service promptly
# and cleanly (SIGTERM). With DOCKER_CHECK_COMPOSE=1 it then brings up docker-compose.yml with
# that image (published on loopback, the token file as its secret) and drives its robot r1 the
# way docs/deployment.md shows. Exits non-zero on any failure; containers, the volume, the
# simulator and a daemon it started are cleaned up on every exit.
#
# Environment (all optional):
#   BASE_IMAGE    base image; default python:3.12-slim when present or pullable, else a local
#                 Debian bookworm image made with debootstrap (LOCAL_BASE, built once, reused)
#   LOCAL_BASE    name of that local base (fusionnav-base:bookworm)
#   IMAGE         tag of the image built (fusionnav:check)
#   DOCKER_STATE  data root of a daemon this script starts (/var/tmp/fusionnav-docker), kept so
#                 that the base image and the build cache survive between runs
#   DOCKER_STATE_REMOVE=1  remove DOCKER_STATE at the end instead (CI: a cold build every run)
#   DOCKER_STORAGE_DRIVER  storage driver of that daemon: overlay2 (default; vfs when overlay2
#                 does not start here) or vfs (works everywhere, copies every layer in full)
#   BUILD_CA_BUNDLE  CA bundle pip trusts in the build (default: PIP_CERT or the host's bundle)
#   DEBIAN_MIRROR debootstrap mirror (http://deb.debian.org/debian)
#   DOCKER_CHECK_COMPOSE=1  also run the compose stage (docker compose or docker-compose)
set -euo pipefail

cd "$(dirname "$0")/.."
REPO=$PWD
VENV_BIN=${VENV_BIN:-$REPO/.venv/bin}
DEFAULT_BASE=python:3.12-slim
LOCAL_BASE=${LOCAL_BASE:-fusionnav-base:bookworm}
IMAGE=${IMAGE:-fusionnav:check}
DOCKER_STATE=${DOCKER_STATE:-/var/tmp/fusionnav-docker}
DOCKER_STORAGE_DRIVER=${DOCKER_STORAGE_DRIVER:-}
DEBIAN_MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
BUILD_CA_BUNDLE=${BUILD_CA_BUNDLE:-${PIP_CERT:-/etc/ssl/certs/ca-certificates.crt}}
MAP=maps/scene2.yaml          # the paper's scene 2, 1 m cells
START_XY='30.5,1.5' GOAL_XY='1.5,30.5' START_THETA=2.356
NEAR_GOAL_XY='24.5,5.5'       # 7 m from the start: the compose stage only shows that r1 drives
ROBOT=r1
NAME=fusionnav-check-$$
VOLUME=$NAME-data

WORK=$(mktemp -d /tmp/fusionnav-check.XXXXXX)
T0=$SECONDS
DOCKERD_PID=
SIM_PID=
STARTED=()
COMPOSE=()
COMPOSE_UP=
TIMINGS=()

log() { printf '[docker-check %3ds] %s\n' "$((SECONDS - T0))" "$*" >&2; }
die() { log "FAILED: $*"; exit 1; }
step_done() { TIMINGS+=("$(printf '%-34s %4ds' "$1" "$((SECONDS - $2))")"); }

cleanup() {
    local rc=$?
    set +e
    if [ -n "$SIM_PID" ] && kill -0 "$SIM_PID" 2>/dev/null; then
        kill "$SIM_PID"; wait "$SIM_PID" 2>/dev/null
    fi
    if [ "$rc" -ne 0 ]; then
        for c in "${STARTED[@]}"; do
            log "last log lines of $c:"; docker logs --tail 30 "$c" 2>&1 | sed 's/^/    /' >&2
        done
        [ -f "$WORK/sim.log" ] && { log "last sim lines:"; tail -n 30 "$WORK/sim.log" >&2; }
    fi
    if [ -n "$COMPOSE_UP" ]; then
        [ "$rc" -eq 0 ] || "${COMPOSE[@]}" logs --tail 20 >&2
        "${COMPOSE[@]}" down -v >/dev/null 2>&1
    fi
    for c in "${STARTED[@]}"; do docker rm -f "$c" >/dev/null 2>&1; done
    docker volume rm "$VOLUME" >/dev/null 2>&1
    if [ -n "$DOCKERD_PID" ]; then
        log "stopping the docker daemon this check started (pid $DOCKERD_PID)"
        local containerd
        containerd=$(cat "$WORK/exec/containerd/containerd.pid" 2>/dev/null)
        kill "$DOCKERD_PID" 2>/dev/null
        for _ in $(seq 1 30); do kill -0 "$DOCKERD_PID" 2>/dev/null || break; sleep 1; done
        if kill -0 "$DOCKERD_PID" 2>/dev/null; then
            log "dockerd did not stop within 30 s; killing it. Its last log lines:"
            tail -n 5 "$WORK/dockerd.log" >&2
            kill -9 "$DOCKERD_PID" 2>/dev/null
        fi
        wait "$DOCKERD_PID" 2>/dev/null
        # the containerd it started, if it outlived it
        if [ -n "$containerd" ] && kill -0 "$containerd" 2>/dev/null; then kill -9 "$containerd"; fi
        umount_under "$DOCKER_STATE/"
        if [ "${DOCKER_STATE_REMOVE:-0}" = 1 ]; then rm -rf "$DOCKER_STATE"; fi
    fi
    umount_under "$WORK/"  # dockerd leaves its network namespace mounted under the exec root
    rm -rf "$WORK"
    if [ "$rc" -eq 0 ]; then log "PASSED in $((SECONDS - T0)) s"; else log "exit $rc"; fi
    exit "$rc"
}
umount_under() { awk -v w="$1" 'index($2, w) == 1 {print $2}' /proc/mounts | sort -r | xargs -r umount; }
trap cleanup EXIT
trap 'exit 130' INT TERM

apt_install() {
    log "installing $* with apt-get"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

# ----------------------------------------------------------------------------- daemon
ensure_daemon() {
    local t=$SECONDS
    command -v docker >/dev/null || apt_install docker.io
    if docker info >/dev/null 2>&1; then
        log "using the running docker daemon"
        return
    fi
    [ "$(id -u)" = 0 ] || die "no docker daemon answers, and starting one needs root"
    command -v dockerd >/dev/null || apt_install docker.io
    mkdir -p "$DOCKER_STATE/data"
    exec 9>"$DOCKER_STATE/lock"
    flock -n 9 || die "another docker-check uses $DOCKER_STATE (lock held)"
    export DOCKER_HOST="unix://$WORK/docker.sock"
    local driver
    for driver in ${DOCKER_STORAGE_DRIVER:-overlay2 vfs}; do
        start_dockerd "$driver" && { step_done "start dockerd ($driver)" "$t"; return; }
    done
    die "dockerd did not start (storage drivers tried: ${DOCKER_STORAGE_DRIVER:-overlay2 vfs})"
}

start_dockerd() { # DRIVER: start dockerd with it; fails (daemon stopped) when it does not answer
    log "starting dockerd ($1, no iptables, no bridge; data root $DOCKER_STATE/data)"
    dockerd --storage-driver="$1" --iptables=false --ip6tables=false --bridge=none \
        --data-root "$DOCKER_STATE/data" --exec-root "$WORK/exec" \
        --pidfile "$WORK/dockerd.pid" -H "$DOCKER_HOST" >"$WORK/dockerd.log" 2>&1 &
    DOCKERD_PID=$!
    for _ in $(seq 1 60); do
        if docker info >/dev/null 2>&1; then
            [ "$(docker info -f '{{.Driver}}')" = "$1" ] && return 0
            break
        fi
        kill -0 "$DOCKERD_PID" 2>/dev/null || break
        sleep 1
    done
    log "dockerd with $1 failed; its last log lines:"
    tail -n 5 "$WORK/dockerd.log" >&2
    kill "$DOCKERD_PID" 2>/dev/null; wait "$DOCKERD_PID" 2>/dev/null
    DOCKERD_PID=
    return 1
}

# ----------------------------------------------------------------------------- base image
build_local_base() {
    local t=$SECONDS root=$WORK/rootfs
    command -v debootstrap >/dev/null || apt_install debootstrap
    log "making $LOCAL_BASE with debootstrap (Debian bookworm minbase + python3)"
    debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates \
        bookworm "$root" "$DEBIAN_MIRROR" >"$WORK/debootstrap.log" 2>&1 \
        || { tail -n 20 "$WORK/debootstrap.log" >&2; die "debootstrap failed"; }
    rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
    tar -C "$root" -c . | docker import -c 'ENV LANG=C.UTF-8' \
        -m "debootstrap bookworm minbase + python3 (scripts/docker-check.sh)" - "$LOCAL_BASE" >/dev/null
    rm -rf "$root"
    step_done "debootstrap base image" "$t"
}

resolve_base() {
    if [ -n "${BASE_IMAGE:-}" ]; then
        docker image inspect "$BASE_IMAGE" >/dev/null 2>&1 || docker pull "$BASE_IMAGE" >/dev/null \
            || die "BASE_IMAGE=$BASE_IMAGE is neither present nor pullable"
    elif docker image inspect "$DEFAULT_BASE" >/dev/null 2>&1 \
            || timeout 120 docker pull "$DEFAULT_BASE" >/dev/null 2>&1; then
        BASE_IMAGE=$DEFAULT_BASE
    else
        log "$DEFAULT_BASE cannot be pulled; using the local base $LOCAL_BASE"
        docker image inspect "$LOCAL_BASE" >/dev/null 2>&1 || build_local_base
        BASE_IMAGE=$LOCAL_BASE
    fi
    log "base image: $BASE_IMAGE"
}

# ----------------------------------------------------------------------------- build
build_image() {
    local t=$SECONDS ctx=$WORK/context
    # The build context is a copy of the work tree (the .dockerignore still filters it) plus the
    # CA bundle pip needs behind a TLS-intercepting proxy; the bundle stays in the builder stage.
    mkdir -p "$ctx"
    tar -C "$REPO" -c --exclude=./.venv --exclude=./.git --exclude=__pycache__ . | tar -x -C "$ctx"
    if [ -r "$BUILD_CA_BUNDLE" ]; then cp "$BUILD_CA_BUNDLE" "$ctx/build-ca.crt"; fi
    # Without buildx the docker CLI needs the classic builder asked for explicitly.
    docker buildx version >/dev/null 2>&1 || export DOCKER_BUILDKIT=0
    log "building $IMAGE"
    # The builder stage gets a tag of its own so that pruning dangling images (below) keeps it:
    # it holds the dependency layer, the slow part of a build.
    docker build --network host --build-arg "BASE_IMAGE=$BASE_IMAGE" --target builder \
        -t "$IMAGE-builder" "$ctx" >"$WORK/build.log" 2>&1 \
        && docker build --network host --build-arg "BASE_IMAGE=$BASE_IMAGE" -t "$IMAGE" "$ctx" \
        >>"$WORK/build.log" 2>&1 || { tail -n 40 "$WORK/build.log" >&2; die "docker build failed"; }
    if [ -n "$DOCKERD_PID" ]; then  # our own daemon: drop the layers of earlier builds (vfs copies)
        docker image prune -f >/dev/null
    fi
    step_done "docker build" "$t"
    log "build steps taken from the cache: $(grep -c 'Using cache' "$WORK/build.log" || true)"
    log "image $IMAGE: $(docker image inspect -f '{{.Size}}' "$IMAGE" | awk '{printf "%.0f MB", $1/1e6}')"
}

# ----------------------------------------------------------------------------- run
HTTP_PORT=$(free_port)
ZENOH_PORT=$(free_port)
API=http://127.0.0.1:$HTTP_PORT
ROUTER_EP=tcp/127.0.0.1:$ZENOH_PORT

# As docker-compose.yml runs the containers: nothing but /tmp (and the volume) writable, no
# capabilities, no privilege gain through set-uid binaries.
HARDENED=(--read-only --tmpfs /tmp --cap-drop ALL --security-opt no-new-privileges)

check_hardened() { # CONTAINER: runs as 10001 on a read-only root with no capabilities
    local c=$1
    [ "$(docker exec "$c" id -u)" = 10001 ] || die "$c does not run as uid 10001"
    [ "$(docker inspect -f '{{.HostConfig.ReadonlyRootfs}}' "$c")" = true ] \
        || die "$c: the root file system is not read-only"
    if docker exec "$c" touch /opt/fusionnav/written 2>/dev/null; then
        die "$c could write to its root file system"
    fi
    docker exec "$c" grep -q '^CapBnd:[[:space:]]*0*$' /proc/1/status \
        || die "$c keeps capabilities: $(docker exec "$c" grep Cap /proc/1/status | tr '\n' ' ')"
    log "$c: uid 10001, read-only root, no capabilities"
}

api() { # METHOD PATH [curl args...]: the response body, with the check's token; fails on an
         # HTTP error
    local method=$1 path=$2; shift 2
    curl -sS --fail-with-body --max-time 60 -H "Authorization: Bearer $TOKEN" -X "$method" \
        "$API$path" "$@"
}

make_token() { # sets TOKEN: a token of every scope in $TOKENS, readable by the image's user
    TOKENS=$WORK/tokens.txt
    TOKEN=$("$VENV_BIN/fusionnav" token create --name docker-check --scopes all --file "$TOKENS" \
        2>/dev/null | head -n 1)
    [ -n "$TOKEN" ] || die "fusionnav token create failed"
    chown 10001:10001 "$TOKENS" 2>/dev/null || chmod 0644 "$TOKENS"  # hashes only
}

check_auth() { # the API refuses a request without the token, and accepts it with the token
    local code
    code=$(curl -s -o /dev/null -w '%{http_code}' --max-time 30 "$API/v1/maps")
    [ "$code" = 401 ] || die "GET /v1/maps without a token answered $code, not 401"
    api GET /v1/maps >/dev/null || die "GET /v1/maps with the token failed"
    log "API tokens: 401 without, 200 with the token (the token file mounted read-only)"
}

start_containers() {
    local t=$SECONDS
    docker volume create "$VOLUME" >/dev/null
    STARTED+=("$NAME-router")
    docker run -d --name "$NAME-router" --network host --no-healthcheck "${HARDENED[@]}" \
        "$IMAGE" router --listen "$ROUTER_EP" >/dev/null
    STARTED+=("$NAME-service")
    docker run -d --name "$NAME-service" --network host -v "$VOLUME:/data" "${HARDENED[@]}" \
        -v "$TOKENS:/run/secrets/fusionnav_tokens:ro" \
        -e FUSIONNAV_API_TOKENS_FILE=/run/secrets/fusionnav_tokens \
        -e FUSIONNAV_HOST=127.0.0.1 -e FUSIONNAV_PORT="$HTTP_PORT" \
        -e FUSIONNAV_ZENOH_MODE=client -e FUSIONNAV_ZENOH_CONNECT="$ROUTER_EP" \
        -e FUSIONNAV_ZENOH_LISTEN= -e FUSIONNAV_ZENOH_MULTICAST=false \
        "$IMAGE" >/dev/null
    check_hardened "$NAME-service"
    log "waiting for the HEALTHCHECK of $NAME-service ($API/healthz)"
    local status=
    for _ in $(seq 1 90); do
        status=$(docker inspect -f '{{.State.Status}} {{.State.Health.Status}}' "$NAME-service")
        case $status in
            "running healthy") break ;;
            running*) sleep 1 ;;
            *) die "the service container stopped: $status" ;;
        esac
    done
    [ "$status" = "running healthy" ] || die "the service did not become healthy: $status"
    api GET /healthz >/dev/null
    api GET /readyz >/dev/null || die "/readyz: the service is healthy but not ready"
    check_auth
    step_done "containers up, service healthy" "$t"
}

upload_map() { # sets MAP_ID: the shipped scene uploaded to the service at $API
    MAP_ID=$(api POST /v1/maps -F "file=@$MAP" -F "image=@${MAP%.yaml}.pgm" | jq -er .id) \
        || die "map upload to $API failed"
    api GET "/v1/maps/$MAP_ID" | jq -e --arg id "$MAP_ID" '.id == $id and .width == 32' >/dev/null \
        || die "GET /v1/maps/$MAP_ID does not describe the uploaded map"
    log "uploaded $MAP as map $MAP_ID"
}

runtime_kernels() { # CONTAINER: the numba kernels it compiled at run time, "file.py: function
    # (line N)": the cache files in its NUMBA_CACHE_DIR that the image's warmed cache (copied
    # there at start) lacks or has differently (an index gains an entry per new compilation)
    docker exec "$1" sh -c 'cd "$NUMBA_CACHE_DIR" && find . -name "*.nb[ic]" |
        while read -r f; do cmp -s "$f" "/opt/numba-cache/$f" || echo "$f"; done' \
        | sed -E 's#^\./(.*)_[0-9a-f]{40}/([^./]+)\.(.+)-([0-9]+)\.py[0-9]+[^.]*(\.[0-9]+)?\.nb[ic]$#\1/\2.py: \3 (line \4)#' \
        | sort -u
}

no_runtime_compile() { # CONTAINER WHEN
    local kernels
    kernels=$(runtime_kernels "$1") || die "cannot read the numba cache of $1"
    if [ -n "$kernels" ]; then
        log "numba kernels compiled at run time ($2), missing from service/warmup.py:"
        printf '%s\n' "$kernels" | sed 's/^/    /' >&2
        die "numba compiled at run time ($2): the cache warmed at build time was not used"
    fi
}

plan_both() {
    local t=$SECONDS planner body
    upload_map
    for planner in astar improved_astar; do
        body=$(jq -n --arg m "$MAP_ID" --arg p "$planner" --argjson s "[$START_XY]" \
            --argjson g "[$GOAL_XY]" \
            '{map_id: $m, planner: $p, start: {x: $s[0], y: $s[1]}, goal: {x: $g[0], y: $g[1]}}')
        api POST /v1/plan -H 'content-type: application/json' -d "$body" \
            -o "$WORK/plan-$planner.json" -w "%{time_total}" >"$WORK/plan-$planner.time" \
            || die "plan with $planner failed"
        jq -e '.smoothed | length >= 2' "$WORK/plan-$planner.json" >/dev/null \
            || die "the $planner plan has no path"
        log "$planner: $(jq -r '"smoothed \(.smoothed_length) m, planning \(.planning_time_ms) ms"' \
            "$WORK/plan-$planner.json"), first request $(cat "$WORK/plan-$planner.time") s"
    done
    no_runtime_compile "$NAME-service" "first plans"
    log "numba cache: the image's kernels were used (no kernel compiled at run time)"
    step_done "upload + plan (both planners)" "$t"
}

drive() { # ROBOT GOAL_XY: post the goal to $API (retrying until the robot's odometry is there), then
          # poll until the navigation succeeds; SIM_PID, when set, must stay alive
    local robot=$1 goal=$2 body state= i
    body=$(jq -n --arg m "$MAP_ID" --argjson g "[$goal]" '{map_id: $m, goal: {x: $g[0], y: $g[1]}}')
    for i in $(seq 1 30); do
        [ -z "$SIM_PID" ] || kill -0 "$SIM_PID" 2>/dev/null || die "fusionnav sim exited"
        if api POST "/v1/robots/$robot/navigate" -H 'content-type: application/json' -d "$body" \
                >"$WORK/navigate.json" 2>&1; then
            state=posted; break
        fi
        sleep 1
    done
    [ "$state" = posted ] || { cat "$WORK/navigate.json" >&2; die "POST /v1/robots/$robot/navigate failed"; }
    log "goal ($goal) posted to $robot after $i attempt(s); waiting for the robot to arrive"
    for _ in $(seq 1 400); do
        [ -z "$SIM_PID" ] || kill -0 "$SIM_PID" 2>/dev/null || die "fusionnav sim exited"
        state=$(api GET "/v1/robots/$robot" | jq -r '.navigation.state // "none"') \
            || die "GET /v1/robots/$robot failed"
        case $state in
            succeeded) break ;;
            failed|cancelled)
                api GET "/v1/robots/$robot" | jq -c '.navigation | {state, reason, message}' >&2
                die "navigation of $robot ended with state $state" ;;
        esac
        sleep 1
    done
    [ "$state" = succeeded ] || die "$robot did not arrive within 400 s (state $state)"
    log "$robot arrived: $(api GET "/v1/robots/$robot" | jq -r '.navigation |
        "travelled \(.travelled) m in \(.elapsed) s, replans \(.replans), min clearance \(.min_clearance) m"')"
}

navigate() {
    local t=$SECONDS
    log "starting fusionnav sim ($ROBOT) on the host against $ROUTER_EP"
    "$VENV_BIN/fusionnav" sim --robot-id "$ROBOT" --map "$MAP" --start "$START_XY,$START_THETA" \
        --connect "$ROUTER_EP" >"$WORK/sim.log" 2>&1 &
    SIM_PID=$!
    drive "$ROBOT" "$GOAL_XY"
    no_runtime_compile "$NAME-service" "navigation"
    step_done "sim + navigate to the goal" "$t"
}

stop_service() { # SIGTERM (docker stop): the service must exit cleanly within its grace period
    local t=$SECONDS code
    docker stop -t 10 "$NAME-service" >/dev/null
    code=$(docker inspect -f '{{.State.ExitCode}}' "$NAME-service")
    [ "$code" = 0 ] || die "the service exited with $code on SIGTERM"
    [ $((SECONDS - t)) -lt 10 ] || die "the service needed the SIGKILL of docker stop"
    log "docker stop: the service exited with 0 after $((SECONDS - t)) s"
}

compose_stack() { # optional: the compose file itself, with the image just built
    if [ "${DOCKER_CHECK_COMPOSE:-0}" != 1 ]; then
        log "compose stage skipped (DOCKER_CHECK_COMPOSE=1 runs docker-compose.yml too)"
        return
    fi
    local t=$SECONDS
    if docker compose version >/dev/null 2>&1; then COMPOSE=(docker compose)
    else command -v docker-compose >/dev/null || apt_install docker-compose; COMPOSE=(docker-compose); fi
    COMPOSE+=(-p "$NAME" -f "$REPO/docker-compose.yml")
    docker tag "$IMAGE" fusionnav:latest
    HTTP_PUBLISH=127.0.0.1:$(free_port) ZENOH_PUBLISH=127.0.0.1:$(free_port) TOKENS_FILE=$TOKENS
    export HTTP_PUBLISH ZENOH_PUBLISH TOKENS_FILE
    API=http://$HTTP_PUBLISH
    # scale-out: the PostgreSQL and HAProxy images of docker/infra.Dockerfile, on the same base
    local target
    for target in postgres haproxy; do
        log "building fusionnav-$target:latest"
        docker build --network host --build-arg "BASE_IMAGE=$BASE_IMAGE" --target "$target" \
            -f "$WORK/context/docker/infra.Dockerfile" -t "fusionnav-$target:latest" \
            "$WORK/context" >>"$WORK/build.log" 2>&1 \
            || { tail -n 40 "$WORK/build.log" >&2; die "docker build of fusionnav-$target failed"; }
    done
    log "compose up (${COMPOSE[*]}; HTTP on $HTTP_PUBLISH, router on $ZENOH_PUBLISH)"
    COMPOSE_UP=1
    "${COMPOSE[@]}" up -d --no-build >"$WORK/compose.log" 2>&1 \
        || { cat "$WORK/compose.log" >&2; die "compose up failed"; }
    local i
    for i in $(seq 1 90); do api GET /readyz >/dev/null 2>&1 && break; sleep 1; done
    api GET /readyz >/dev/null || die "the compose service did not get ready"
    check_auth
    SIM_PID=
    upload_map
    drive r1 "$NEAR_GOAL_XY"
    step_done "compose: up, upload, drive r1" "$t"
}

main() {
    local tool
    for tool in curl jq; do command -v "$tool" >/dev/null || apt_install "$tool"; done
    [ -x "$VENV_BIN/fusionnav" ] || die "no $VENV_BIN/fusionnav: run make setup first"
    make_token
    ensure_daemon
    resolve_base
    build_image
    start_containers
    plan_both
    navigate
    stop_service
    compose_stack
    log "timings:"
    printf '    %s\n' "${TIMINGS[@]}" >&2
}

main "$@"; exit  # on one line: bash has read the whole file before main runs
