# skyhold server image: one stripped static binary on an empty base.
#
# Two ways to build it, both for the building machine's architecture
# (x86_64 or aarch64, from the platform build arguments):
#   docker build -t skyhold .
#       compiles inside a Rust builder image (needs registry access);
#   make image
#       compiles the static binary on the host, strips it into
#       target/image/<arch>/skyhold and copies it in, so that no image is
#       pulled (podman on a machine with no registry access):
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
ARG TARGETARCH
WORKDIR /src
COPY . .
RUN case "${TARGETARCH:-$(dpkg --print-architecture)}" in \
        amd64) triple=x86_64-unknown-linux-gnu ;; \
        arm64) triple=aarch64-unknown-linux-gnu ;; \
        *) echo "unsupported architecture ${TARGETARCH}" >&2; exit 1 ;; \
    esac \
 && RUSTFLAGS="-C target-feature=+crt-static" \
    cargo build --profile image --locked --target "$triple" --bin skyhold \
 && strip -o /skyhold "target/$triple/image/skyhold" \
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

# `make image`: the binary the host built and stripped (no pull).
FROM runtime AS prebuilt
ARG TARGETARCH
COPY --chown=65534:65534 target/image/state/ /var/lib/skyhold/
VOLUME /var/lib/skyhold
COPY target/image/${TARGETARCH}/skyhold /skyhold

# The default: compiled in the builder stage.
FROM runtime AS built
COPY --from=builder --chown=65534:65534 /state/ /var/lib/skyhold/
VOLUME /var/lib/skyhold
COPY --from=builder /skyhold /skyhold
