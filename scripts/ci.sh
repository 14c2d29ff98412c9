#!/usr/bin/env bash
# `make ci`: the CI steps named as arguments, in turn, each with the time it
# took (the run must stay under 30 minutes on 2 cores; the times say where
# it goes).
#
# The fuzz targets' instrumented build shares nothing with the test build
# (its own flags, its own target directory), and the suites leave a core
# idle much of the time (the docs' commands, the Python loops, pip). So it
# starts first, at nice 19, beside every step: it takes only the CPU the
# steps leave, and `fuzz-ci` waits for it before running the targets.
set -uo pipefail
MAKE=${MAKE:-make}
begin=$(date +%s)
mkdir -p target

# Its own session, so that a failed run stops the whole background build.
setsid bash -c 'start=$(date +%s); nice -n 19 "$0" --no-print-directory fuzz-build; rc=$?
    echo "fuzz-build ended ($rc) after $(( $(date +%s) - start )) s"; exit $rc' "$MAKE" \
    > target/fuzz-build.log 2>&1 &
build=$!
trap 'kill -- -$build 2>/dev/null' EXIT

for step in "$@"; do
    start=$(date +%s)
    if [ "$step" = fuzz-ci ]; then
        if ! wait $build; then
            tail -40 target/fuzz-build.log
            echo "ci: fuzz-build FAILED (log: target/fuzz-build.log)"
            exit 1
        fi
        echo "ci: $(tail -1 target/fuzz-build.log), in the background; waited $(( $(date +%s) - start )) s for it"
    fi
    "$MAKE" --no-print-directory "$step" || { echo "ci: $step FAILED"; exit 1; }
    echo "ci: $step took $(( $(date +%s) - start )) s"
done
echo "ci: all steps passed in $(( $(date +%s) - begin )) s"
