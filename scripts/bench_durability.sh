#!/usr/bin/env bash
# What durability costs, measured in one run beside the in-memory figures
# (docs/benchmarks.md, "Durability"): the stream (64 sessions on 64 streams)
# and batch (1,000 sessions in batches of 1,000) runs of `skyhold bench`,
# each with the in-process server's sessions in memory (`--state-dir ''`)
# and on a state directory (the default of `skyhold serve`), and, when
# redis-server is installed, in a Redis of its own on a loopback port (as a
# replica set's `--state-url`), alternated ROUNDS times so that the
# machine's drift hits all alike; then the time `skyhold serve` takes to
# restore RESTORE_SESSIONS stored sessions.
#
#   scripts/bench_durability.sh                        # 5 s runs, 2 rounds, 100,000 sessions
#   BENCH_DURATION=2 ROUNDS=1 RESTORE_SESSIONS=10000 scripts/bench_durability.sh
#
# JSON records go to $BENCH_OUT (default target/bench), the state
# directories to a temporary directory that is removed at the end.
set -euo pipefail
cd "$(dirname "$0")/.."

OUT=${BENCH_OUT:-target/bench}
DURATION=${BENCH_DURATION:-5}
WARMUP=${BENCH_WARMUP:-1}
ROUNDS=${ROUNDS:-2}
RESTORE_SESSIONS=${RESTORE_SESSIONS:-100000}
BIN=target/release/skyhold
STATE=$(mktemp -d -t skyhold-bench-state-XXXXXX)
REDIS_PID=
trap '[ -n "$REDIS_PID" ] && kill "$REDIS_PID"; rm -rf "$STATE"' EXIT
mkdir -p "$OUT"

cargo build --release --quiet

# bench NAME ARGS...: one `skyhold bench` run, its stderr kept apart.
bench() {
    local name=$1
    shift
    echo "\$ skyhold bench $* --duration $DURATION --warmup $WARMUP --json $OUT/$name.json"
    if ! "$BIN" bench "$@" --duration "$DURATION" --warmup "$WARMUP" --json "$OUT/$name.json" \
        >/dev/null 2>"$OUT/$name.stderr"; then
        echo "bench_durability.sh: $name failed; its stderr:" >&2
        cat "$OUT/$name.stderr" >&2
        exit 1
    fi
}

echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ), nproc: $(nproc), loadavg: $(cut -d' ' -f1-3 /proc/loadavg)"
# A Redis persisting nothing (what its own persistence costs is Redis's);
# each run gets a fresh database number.
REDIS_URL=
if command -v redis-server >/dev/null; then
    REDIS_PORT=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
    redis-server --bind 127.0.0.1 --port "$REDIS_PORT" --save '' --appendonly no --dir "$STATE" >/dev/null &
    REDIS_PID=$!
    for _ in $(seq 1 100); do
        (echo >"/dev/tcp/127.0.0.1/$REDIS_PORT") 2>/dev/null && break
        sleep 0.05
    done
    REDIS_URL="redis://127.0.0.1:$REDIS_PORT"
else
    echo "redis-server not installed: the shared store's rows are left out"
fi
STREAM=(--mode stream --sessions 64 --streams 64)
BATCH=(--mode batch --sessions 1000 --batch-size 1000)
for round in $(seq 1 "$ROUNDS"); do
    bench "durability_stream_memory_$round" "${STREAM[@]}"
    bench "durability_stream_durable_$round" "${STREAM[@]}" --state-dir "$STATE/stream-$round"
    bench "durability_batch_memory_$round" "${BATCH[@]}"
    bench "durability_batch_durable_$round" "${BATCH[@]}" --state-dir "$STATE/batch-$round"
    if [ -n "$REDIS_URL" ]; then
        bench "durability_stream_redis_$round" "${STREAM[@]}" --state-url "$REDIS_URL/$((2 * round))"
        bench "durability_batch_redis_$round" "${BATCH[@]}" --state-url "$REDIS_URL/$((2 * round + 1))"
    fi
done

python3 - "$OUT" "$ROUNDS" "$REDIS_URL" <<'EOF'
import json, sys
out, rounds, redis = sys.argv[1], int(sys.argv[2]), bool(sys.argv[3])
def throughput(name):
    records = json.load(open(f"{out}/{name}.json"))
    [control] = [r for r in records if r["service"] == "control"]
    assert control["errors"] == 0, f"{name}: {control['errors']} errors"
    return control["throughput_steps_per_s"]
print()
stores = [("durable", "redb file")] + ([("redis", "Redis")] if redis else [])
print("| run | store | round | in memory, steps/s | stored, steps/s | stored / memory |")
print("|---|---|---|---|---|---|")
for form in ("stream", "batch"):
    for store, label in stores:
        ratios = []
        for r in range(1, rounds + 1):
            mem = throughput(f"durability_{form}_memory_{r}")
            dur = throughput(f"durability_{form}_{store}_{r}")
            ratios.append(dur / mem)
            print(f"| {form} | {label} | {r} | {mem:,.0f} | {dur:,.0f} | {dur / mem:.3f} |")
        print(f"| {form} | {label} | mean | | | {sum(ratios) / len(ratios):.3f} |")
EOF

# Restore: RESTORE_SESSIONS sessions created (each stepped a few times) on a
# state directory, then a fresh `skyhold serve` on it; its log says how long
# reading them back took (health answers SERVING only after it).
echo
bench durability_restore_fill --mode memory --sessions "$RESTORE_SESSIONS" --state-dir "$STATE/restore"
du -sh "$STATE/restore" | sed 's/^/state directory: /'
LOG="$OUT/durability_restore.log"
"$BIN" serve --addr 127.0.0.1:0 --state-dir "$STATE/restore" --log-format json \
    --max-sessions "$RESTORE_SESSIONS" >"$OUT/durability_restore.stdout" 2>"$LOG" &
SERVER=$!
for _ in $(seq 1 600); do
    grep -q listening "$OUT/durability_restore.stdout" && break
    sleep 0.1
done
kill -TERM "$SERVER"
wait "$SERVER"
python3 - "$LOG" <<'EOF'
import json, sys
log = sys.argv[1]
for line in open(log):
    record = json.loads(line)
    fields = record.get("fields", {})
    if fields.get("message") == "sessions restored from the state store":
        print(f"restored {fields['sessions']} sessions in {float(fields['restore_seconds']):.2f} s")
        break
else:
    sys.exit(f"no restore line in {log}")
EOF
