# skyhold server image: the stripped release binary and the shared
# libraries it loads (the C library and its loader, from the machine that
# built it) on an empty base.
#
# Two ways to build it, both for the building machine's architecture:
#   docker build -t skyhold .
#       compiles inside a Rust builder image (needs registry access);
#   make image
#       takes the host's release build (the one the tests ran), lays it out
#       with scripts/image_root.sh in target/image/<arch>/ and copies it in,
#       so that no image is pulled (podman on a machine with no registry
#       access):
#       podman build --format docker --pull=never --target prebuilt -t skyhold .
#   (`--format docker`: the OCI format has no HEALTHCHECK and podman would
#   drop it.)
#
# Inside the container the server listens on 0.0.0.0:50051 (SKYHOLD_ADDR;
# the health check follows it), serves Prometheus metrics on 0.0.0.0:9090
# (SKYHOLD_METRICS_ADDR; empty turns them off), logs JSON and keeps its
# sessions in the volume /var/lib/skyhold (SKYHOLD_STATE_DIR). Its grace
# period for open streams after SIGTERM is 5 s, inside the 10 s engines
# give `stop` before they kill: the sessions are checkpointed and committed
# before it exits 0. Run it read-only, as any non-root user:
#   podman run --read-only --user 65534:65534 -v skyhold-state:/var/lib/skyhold -p 50051:50051 skyhold

ARG TARGETARCH

FROM docker.io/library/rust:1.95-slim-bookworm AS builder
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin skyhold \
 && scripts/image_root.sh target/release/skyhold /root-fs \
 && mkdir /state

# What every image is, whichever way its binary came.
FROM scratch AS runtime
ENV SKYHOLD_ADDR=0.0.0.0:50051 \
    SKYHOLD_METRICS_ADDR=0.0.0.0:9090 \
    SKYHOLD_LOG_FORMAT=json \
    SKYHOLD_STATE_DIR=/var/lib/skyhold \
    SKYHOLD_GRACE_PERIOD=5s
EXPOSE 50051 9090
USER 65534:65534
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 CMD ["/skyhold", "health"]
ENTRYPOINT ["/skyhold"]
CMD ["serve"]

# `make image`: the root the host laid out from its release build (no pull).
FROM runtime AS prebuilt
ARG TARGETARCH
COPY --chown=65534:65534 target/image/state/ /var/lib/skyhold/
VOLUME /var/lib/skyhold
COPY target/image/${TARGETARCH}/ /

# The default: compiled in the builder stage.
FROM runtime AS built
COPY --from=builder --chown=65534:65534 /state/ /var/lib/skyhold/
VOLUME /var/lib/skyhold
COPY --from=builder /root-fs/ /
