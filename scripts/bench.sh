#!/usr/bin/env bash
# Reproduces the figures of docs/benchmarks.md: every `skyhold bench` run
# (each with its echo baseline in the same invocation), the memory run, the
# criterion benches and the Python client bench. Tables go to stdout, JSON
# records and the machine description to $BENCH_OUT (default target/bench).
#
#   scripts/bench.sh                  # everything, 5 s per run (docs/benchmarks.md: how long)
#   BENCH_DURATION=2 scripts/bench.sh # shorter runs
#   BENCH_ONLY="stream batch" scripts/bench.sh   # a subset of the sections
#
# Sections: stream unary open batch memory criterion python.
set -euo pipefail
cd "$(dirname "$0")/.."

OUT=${BENCH_OUT:-target/bench}
DURATION=${BENCH_DURATION:-5}
WARMUP=${BENCH_WARMUP:-1}
ONLY=${BENCH_ONLY:-stream unary open batch memory criterion python}
BIN=target/release/skyhold
mkdir -p "$OUT"

want() { [[ " $ONLY " == *" $1 "* ]]; }

# quiet NAME COMMAND...: runs COMMAND with its stderr (progress bars, the
# server's logs) in $OUT/NAME.stderr, out of the tables' way; if it fails,
# says which and shows that stderr, then stops.
quiet() {
    local name=$1
    shift
    if ! "$@" 2>"$OUT/$name.stderr"; then
        echo "bench.sh: $name failed; its stderr ($OUT/$name.stderr):" >&2
        cat "$OUT/$name.stderr" >&2
        exit 1
    fi
}

run() {
    # run NAME ARGS...: one `skyhold bench` invocation, echoed so the docs can quote it.
    local name=$1
    shift
    echo
    echo "\$ skyhold bench $* --duration $DURATION --warmup $WARMUP --json $OUT/$name.json"
    quiet "$name" "$BIN" bench "$@" --duration "$DURATION" --warmup "$WARMUP" --json "$OUT/$name.json"
}

cargo build --release --quiet

{
    echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
    echo "nproc: $(nproc)"
    echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //')"
    echo "kernel: $(uname -r)"
    echo "loadavg at start: $(cut -d' ' -f1-3 /proc/loadavg)"
    echo "rustc: $(rustc --version)"
} | tee "$OUT/machine.txt"

if want stream; then
    run stream_1 --mode echo,stream --sessions 1
    run stream_64 --mode echo,stream --sessions 64 --streams 64
fi
if want unary; then
    run unary_1 --mode echo,unary --sessions 1
fi
if want open; then
    run open_50x1khz --mode echo,stream --sessions 50 --rate 1000
fi
if want batch; then
    run batch_1000 --mode echo,batch --sessions 1000 --batch-size 1000
    run batch_1000_commands --mode echo,batch --sessions 1000 --batch-size 1000 --view commands
    run batch_1000_commands_2t --mode echo,batch --sessions 1000 --batch-size 1000 --view commands --server-threads 2
    run batch_2x1000 --mode echo,batch --sessions 2000 --batch-size 1000 --server-threads 2
    run batch_1000_cascade --mode echo,batch --sessions 1000 --batch-size 1000 --controller cascade
fi
if want memory; then
    run memory_100k --mode memory --sessions 100000
fi
if want criterion; then
    echo
    echo "\$ cargo bench --bench codec"
    quiet codec cargo bench --quiet --bench codec >"$OUT/codec.log"
    grep -E "^codec|time:|thrpt:" "$OUT/codec.log" | tee "$OUT/codec.txt"
    if [ -f benches/controller_step.rs ]; then
        echo
        echo "\$ cargo bench --bench controller_step"
        quiet controller_step cargo bench --quiet --bench controller_step >"$OUT/controller_step.log"
        grep -E 'time:|thrpt:|^[a-z_/]+' "$OUT/controller_step.log" | tee "$OUT/controller_step.txt"
    fi
    echo
    echo "\$ cargo bench --bench batch_split"
    quiet batch_split cargo bench --quiet --bench batch_split >"$OUT/batch_split.log"
    grep -E 'time:|thrpt:|^[a-z_/0-9]+' "$OUT/batch_split.log" | tee "$OUT/batch_split.txt"
fi
if want python; then
    PY=.venv/bin/python
    if [ ! -x "$PY" ]; then
        python3 -m venv .venv
    fi
    "$PY" -m pip install --quiet ./clients/python
    echo
    echo "\$ $PY clients/python/bench/bench_client.py --duration $DURATION --warmup $WARMUP --json $OUT/python.json"
    quiet python env SKYHOLD_BIN="$BIN" "$PY" clients/python/bench/bench_client.py \
        --duration "$DURATION" --warmup "$WARMUP" --json "$OUT/python.json"
fi
echo
echo "loadavg at end: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$OUT/machine.txt"
