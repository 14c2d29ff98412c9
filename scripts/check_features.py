#!/usr/bin/env python3
"""`cargo build --release` must compile nothing the test build has not.

The test build (`cargo test --release --workspace --no-run`) is the one
release build every test shares; the README's `cargo run --release` builds
the binary again, and would compile a second flavour of any crate whose
features differ between the two (dev-dependencies turn features on). This
compares cargo's unit graphs of the two builds (no compiling) and names
every unit of the plain build that the test build lacks.
"""

import json
import os
import subprocess
import sys

CARGO = os.environ.get("CARGO", "cargo")


def units(*args):
    env = dict(os.environ, RUSTC_BOOTSTRAP="1")  # --unit-graph is unstable
    out = subprocess.run(
        [CARGO, *args, "--release", "--unit-graph", "-Z", "unstable-options"],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    graph = json.loads(out)
    return {
        (u["pkg_id"], u["target"]["name"], u["mode"], tuple(u["features"]))
        for u in graph["units"]
    }


def main():
    tests = units("test", "--workspace", "--no-run")
    extra = units("build") - tests
    for pkg, target, mode, features in sorted(extra):
        print(f"only in `cargo build`: {pkg} {target} ({mode}) features {list(features)}")
    if extra:
        print(
            "give the root package's dependencies these features (Cargo.toml, "
            "the block above [dev-dependencies]) so that both builds agree"
        )
        sys.exit(1)
    print("cargo build reuses the test build: ok")


if __name__ == "__main__":
    main()
