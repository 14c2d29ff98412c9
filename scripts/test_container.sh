#!/usr/bin/env bash
# `make test-container`: the image run as a user runs it, with podman on
# loopback ports (no pull, no registry):
#   1. read-only root, non-root user, a named state volume, gRPC and metrics
#      on free loopback ports (SKYHOLD_ADDR, SKYHOLD_METRICS_ADDR: the health
#      check must follow them);
#   2. its HEALTHCHECK run until it reports healthy (podman runs no timers
#      without systemd, so the test runs the check itself);
#   3. the Python compliance suite against it;
#   4. a scrape of its metrics endpoint that sees the suite's steps;
#   5. `podman kill` (SIGKILL) with streams open, `podman start` on the same
#      volume: every session resumes bit for bit (scripts/container_resume.py,
#      the client replaying what was not committed);
#   6. `podman stop` exits 0 before the stop timeout (no SIGKILL needed).
# Usage: scripts/test_container.sh IMAGE   (SKYHOLD_BIN: a skyhold binary for
# the resume check's twin server; default the binary inside the image).
set -euo pipefail
cd "$(dirname "$0")/.."

IMAGE=${1:?usage: $0 IMAGE}
NAME=skyhold-test-$$
VOLUME=skyhold-test-state-$$
PYTHON=${PYTHON:-.venv/bin/python}
STOP_TIMEOUT=10
WORK=$(mktemp -d -t skyhold-container-XXXXXX)

# Debian's podman on a host without systemd needs this (docs/deployment.md).
if [ -z "${CONTAINERS_CONF:-}" ]; then
    printf '[containers]\ndefault_ulimits = []\n' >"$WORK/containers.conf"
    export CONTAINERS_CONF=$WORK/containers.conf
fi

cleanup() {
    podman rm -f -t 0 "$NAME" >/dev/null 2>&1 || true
    podman volume rm -f "$VOLUME" >/dev/null 2>&1 || true
    rm -rf "$WORK"
}
trap cleanup EXIT

free_port() { "$PYTHON" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
GRPC_PORT=$(free_port)
METRICS_PORT=$(free_port)
ADDR=127.0.0.1:$GRPC_PORT

size=$(podman image inspect --format '{{.Size}}' "$IMAGE")
echo "test-container: image $IMAGE, $((size / 1000)) kB"
if ((size > 22000000)); then
    echo "test-container: the image is over 22 MB" >&2
    exit 1
fi
health=$(podman image inspect --format '{{json .HealthCheck}}' "$IMAGE")
if [ "$health" = "null" ]; then
    echo "test-container: the image has no HEALTHCHECK (built without --format docker?)" >&2
    exit 1
fi

podman volume create "$VOLUME" >/dev/null
podman run -d --name "$NAME" --read-only --user 65534:65534 --network host \
    -e SKYHOLD_ADDR="$ADDR" -e SKYHOLD_METRICS_ADDR="127.0.0.1:$METRICS_PORT" \
    -v "$VOLUME:/var/lib/skyhold" "$IMAGE" >/dev/null 2>"$WORK/run.err" \
    || { cat "$WORK/run.err" >&2; exit 1; }

wait_healthy() {
    for _ in $(seq 1 120); do
        if podman healthcheck run "$NAME" >/dev/null 2>&1; then
            echo "test-container: healthy ($(podman inspect --format '{{.State.Health.Status}}' "$NAME"))"
            return 0
        fi
        sleep 0.5
    done
    echo "test-container: not healthy after 60 s; its logs:" >&2
    podman logs "$NAME" >&2 || true
    return 1
}
wait_healthy
user=$(podman inspect --format '{{.Config.User}}' "$NAME")
echo "test-container: running as $user, read-only root: $(podman inspect --format '{{.HostConfig.ReadonlyRootfs}}' "$NAME")"

echo "test-container: the compliance suite against $ADDR"
SKYHOLD_ADDRESS=$ADDR "$PYTHON" -m pytest clients/python/tests/compliance -q -ra -p no:cacheprovider

echo "test-container: metrics at 127.0.0.1:$METRICS_PORT"
"$PYTHON" scripts/container_metrics.py "127.0.0.1:$METRICS_PORT"

echo "test-container: SIGKILL mid-stream, start again on the same volume"
"$PYTHON" scripts/container_resume.py "$ADDR" "$NAME"

started=$(date +%s%N)
podman stop -t "$STOP_TIMEOUT" "$NAME" >/dev/null
stopped=$(date +%s%N)
code=$(podman inspect --format '{{.State.ExitCode}}' "$NAME")
echo "test-container: podman stop took $(((stopped - started) / 1000000)) ms (timeout ${STOP_TIMEOUT} s), exit code $code"
if [ "$code" != 0 ]; then
    echo "test-container: the container did not exit 0 on SIGTERM; its logs:" >&2
    podman logs --tail 20 "$NAME" >&2
    exit 1
fi
echo "test-container: ok"
