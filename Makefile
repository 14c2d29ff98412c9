# skyhold's entry points.
#   make test    everything that needs only cargo, python3 and node (npm)
#   make ci      format, lint and contract checks, then `make test`
#   make serve   run the server on 127.0.0.1:50051 (ARGS="--addr ..." to change)
#   make bench   reproduce docs/benchmarks.md (JSON in target/bench/)
#   make fuzz    run every fuzz target for FUZZ_SECONDS (default 300) each
#   make soak    the soak: SOAK_SESSIONS streaming for SOAK_SECONDS (docs/reliability.md)
#   make sweep   every JSBSim model of the wheel and the MuJoCo Aerosonde (docs/closed_loops.md)
#   make image   the container image, from the release build here (podman, no pull)
#   make test-container  the image run read-only as non-root, tested (docs/deployment.md)
#   make test-cluster    three replicas behind nginx, a SIGKILL and a drain (docs/deployment.md)
#
# Everything shares one release build in target/: clippy, the Rust tests, the
# binary the tests start and the server the Python tests start.

CARGO ?= cargo
ARGS ?=
# buf comes from the npm registry, installed here (inside the gitignored target/).
TOOLS := target/tools
BUF_VERSION := 1.76.0
BUF := $(TOOLS)/node_modules/.bin/buf

.PHONY: all build test rust-test python-test node-test test-cluster deploy-check ci fmt-check clippy python-lint check-layers check-features buf-lint buf-breaking serve bench fuzz fuzz-build fuzz-ci soak soak-ci sweep image test-container

all: build

build:
	$(CARGO) build --release

test: rust-test python-test node-test

rust-test:
	$(CARGO) test --release --workspace --no-fail-fast

# The server binary the Python tests start is the one `cargo test` builds
# (dev-dependencies change the feature set, so a plain `cargo build` would
# compile every dependency a second time).
python-test:
	@if [ -f clients/python/Makefile ]; then \
		$(CARGO) test --release --workspace --no-run && \
		SKYHOLD_BIN=$(CURDIR)/target/release/skyhold $(MAKE) -C clients/python test; \
	else \
		echo "clients/python has no Makefile: Python client tests skipped"; \
	fi

# The contract from Node.js with @grpc/grpc-js (tests/grpc-js/: its own
# HTTP/2, keepalive and compression), on the same release binary; its
# packages are those of its lock file, from the npm registry.
GRPC_JS := tests/grpc-js
node-test:
	$(CARGO) test --release --workspace --no-run
	npm ci --prefix $(GRPC_JS) --no-audit --no-fund --loglevel=error
	cd $(GRPC_JS) && SKYHOLD_BIN=$(CURDIR)/target/release/skyhold node --test

# The replica set behind nginx (clients/python/tests/cluster/), on the same
# release binary as the Python tests.
test-cluster:
	$(CARGO) test --release --workspace --no-run
	SKYHOLD_BIN=$(CURDIR)/target/release/skyhold $(MAKE) -C clients/python cluster

# deploy/kubernetes/ against the Kubernetes API's schemas, offline, with the
# kubernetes-validate the Python client's venv installs.
deploy-check:
	$(MAKE) -C clients/python deps
	.venv/bin/kubernetes-validate --strict --quiet deploy/kubernetes/*.yaml

# Each step in turn, with its time, and the fuzz build beside them at low
# priority (scripts/ci.sh). clippy comes after the test build: it reuses
# that build's proc macros and build-script runs (same profile), and only
# checks the crates themselves.
CI_STEPS := fmt-check check-layers check-features buf-lint buf-breaking python-lint deploy-check rust-test clippy python-test node-test test-cluster test-container fuzz-ci soak-ci
ci:
	@MAKE="$(MAKE)" scripts/ci.sh $(CI_STEPS)

fmt-check:
	$(CARGO) fmt --all --check
	$(CARGO) fmt --manifest-path fuzz/Cargo.toml --check

clippy:
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings

python-lint:
	$(MAKE) -C clients/python lint

# The crate graph is the layering (docs/architecture.md): the control core and
# the simulator never see the transport, the server never sees the plots.
check-layers:
	@for crate in skyhold-control skyhold-sim; do \
		if $(CARGO) tree --quiet -p $$crate -e normal | grep -E ' (tonic|prost|tokio|hyper)[ -]'; then \
			echo "$$crate depends on a transport crate (above): the domain must not"; exit 1; fi; \
	done
	@if $(CARGO) tree --quiet -p skyhold-server -e normal | grep -E ' (plotters|indicatif|clap)[ -]'; then \
		echo "skyhold-server depends on a CLI or plotting crate (above)"; exit 1; fi
	@echo "crate layers: ok"

# The README's `cargo run --release` reuses the test build's crates.
check-features:
	@CARGO=$(CARGO) scripts/check_features.py

$(BUF):
	mkdir -p $(TOOLS)
	npm install --prefix $(TOOLS) --no-audit --no-fund --loglevel=error @bufbuild/buf@$(BUF_VERSION)
	@touch $@

buf-lint: $(BUF)
	$(BUF) lint

# Compares the contract with main. On main itself with proto/ unchanged
# (CI runs on a clone of main), compares with main's previous commit; with
# no earlier contract to compare with, says so and passes.
buf-breaking: $(BUF)
	@if ! git rev-parse -q --verify 'main^{commit}' >/dev/null; then \
		echo "buf breaking: main has no commit yet, nothing to compare with"; \
	elif [ "$$(git rev-parse HEAD)" != "$$(git rev-parse main)" ] || ! git diff --quiet HEAD -- proto; then \
		echo "buf breaking --against main"; \
		$(BUF) breaking --against '.git#branch=main'; \
	elif base=$$(git rev-parse -q --verify 'main~1^{commit}') && git cat-file -e "$$base:proto/skyhold/v1" 2>/dev/null; then \
		echo "buf breaking --against main~1 ($$base)"; \
		$(BUF) breaking --against ".git#ref=$$base"; \
	else \
		echo "buf breaking: main's previous commit has no contract, nothing to compare with"; \
	fi

serve:
	$(CARGO) run --release -- serve $(ARGS)

# The image: the release binary the tests ran (`cargo build --release`
# reuses the test build, `make check-features`), stripped, with the shared
# libraries it loads (scripts/image_root.sh), on an empty base, for this
# machine's architecture. CI builds nothing for it; `podman build` pulls
# nothing.
# The platform's architecture as container engines name it (TARGETARCH).
IMAGE_ARCH := $(subst aarch64,arm64,$(subst x86_64,amd64,$(shell uname -m)))
RELEASE_BIN := target/release/skyhold
IMAGE ?= localhost/skyhold:latest

image:
	$(CARGO) build --release --locked --bin skyhold
	scripts/image_root.sh $(RELEASE_BIN) target/image/$(IMAGE_ARCH)
	mkdir -p target/image/state
	podman build --format docker --pull=never --target prebuilt \
		--build-arg TARGETARCH=$(IMAGE_ARCH) -t $(IMAGE) .

# The image as users run it (scripts/test_container.sh): read-only, non-root,
# a state volume, healthy, the Python compliance suite against it, a metrics
# scrape, SIGKILL mid-stream and a resume bit for bit, a clean `podman stop`.
test-container: image
	SKYHOLD_BIN=$(CURDIR)/$(RELEASE_BIN) scripts/test_container.sh $(IMAGE)

# BENCH_DURATION=2 or BENCH_ONLY="stream batch" to narrow it.
bench:
	scripts/bench.sh

# Fuzzing with cargo-fuzz (libFuzzer) on the stable toolchain: cargo-fuzz
# needs nightly flags, which RUSTC_BOOTSTRAP allows. The targets are the
# files in fuzz/fuzz_targets/; each run starts from the committed seeds in
# fuzz/corpus/<target>/ and keeps what it finds in target/fuzz-corpus/.
# No sanitizer: the code under test is safe Rust, and the build stays
# one instrumented profile (FUZZ_SANITIZER=address for AddressSanitizer).
# A crash, a hang (an input over 10 s) or a panic fails the run and leaves
# the input in fuzz/artifacts/<target>/.
FUZZ_SECONDS ?= 300
FUZZ_CI_SECONDS ?= 15
FUZZ_SANITIZER ?= none
FUZZ_TARGETS := $(notdir $(basename $(wildcard fuzz/fuzz_targets/*.rs)))
FUZZ := RUSTC_BOOTSTRAP=1 $(CARGO) fuzz
FUZZ_FLAGS := -O --sanitizer $(FUZZ_SANITIZER) --target-dir $(CURDIR)/target/fuzz

fuzz-build:
	$(FUZZ) build $(FUZZ_FLAGS)

fuzz: fuzz-build
	@for t in $(FUZZ_TARGETS); do \
		mkdir -p target/fuzz-corpus/$$t; \
		echo "fuzz: $$t for $(FUZZ_SECONDS) s"; \
		$(FUZZ) run $(FUZZ_FLAGS) $$t target/fuzz-corpus/$$t fuzz/corpus/$$t -- \
			-max_total_time=$(FUZZ_SECONDS) -timeout=10 -rss_limit_mb=2048 \
			-print_final_stats=1 > target/fuzz-$$t.log 2>&1 \
			|| { tail -60 target/fuzz-$$t.log; echo "fuzz: $$t FAILED (log: target/fuzz-$$t.log)"; exit 1; }; \
		grep -h "^Done " target/fuzz-$$t.log | sed "s/^/fuzz: $$t: /"; \
	done

fuzz-ci:
	$(MAKE) fuzz FUZZ_SECONDS=$(FUZZ_CI_SECONDS)

# The soak (tests/soak.rs) against the release binary the tests build.
SOAK_SECONDS ?= 180
SOAK_SESSIONS ?= 500
SOAK_CI_SECONDS ?= 15
SOAK_CI_SESSIONS ?= 200

soak:
	SKYHOLD_SOAK_SECONDS=$(SOAK_SECONDS) SKYHOLD_SOAK_SESSIONS=$(SOAK_SESSIONS) \
		$(CARGO) test --release --workspace --test soak -- --ignored --nocapture

soak-ci:
	$(MAKE) soak SOAK_SECONDS=$(SOAK_CI_SECONDS) SOAK_SESSIONS=$(SOAK_CI_SESSIONS)

# The closed-loop sweep of docs/closed_loops.md (table in target/sweep/).
sweep:
	$(CARGO) test --release --workspace --no-run
	SKYHOLD_BIN=$(CURDIR)/target/release/skyhold $(MAKE) -C clients/python sweep
