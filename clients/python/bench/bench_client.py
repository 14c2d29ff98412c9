"""Python client bench: steps per second from one Python stream, and
session-steps per second in batches, against a real skyhold server.

    .venv/bin/python clients/python/bench/bench_client.py --json target/bench/python.json

Starts the repository's server with `skyhold.LocalServer` unless `--address`
names one. Each mode is closed loop on one Python thread (lockstep: send, wait
for the answer, send the next), as a simulator loop driving one vehicle or a
formation would be:

  raw-stream    the generated stub alone (`StepStream` fed from a queue, the
                request filled in place in its stream message), the floor of
                grpcio in Python under the client API
  stream        the client API: `Session.stream()` and `SessionStream.step`
  aio-stream    the asyncio client: `AsyncSession.stream()` on grpc.aio
  unary         the client API: `Session.step`
  batch         `Client.step_batch` with --batch-size sessions per call
  batch-stream  `Client.batch_stream().step_batch`, --batch-size sessions
  formation     `Client.formation(...).step` on --batch-size sessions, the
                inputs numpy arrays and the commands read as one array

Requests are built per step (as a caller would) from a precomputed table of
inputs and each answer's command is read (as a control loop would), so the
figures include the Python cost of building and reading messages but not of
a simulator.

The raw-stream floor runs in every invocation that runs `stream` or
`aio-stream`, right before them, and their records carry `baseline` and
`ratio_to_baseline` {`p50`, `p99`, `throughput`} against it. `formation` runs
after `batch-stream` (added when not asked for), the same sessions' worth
of steps through per-session messages, and its record carries the same
ratios against it. `--repeat N` runs the
modes N times over, each round with its own floor, as the machine's load
drifts between rounds.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import platform
import queue
import statistics
import sys
import time
from typing import Callable, Optional

import grpc
import numpy as np

from skyhold import AsyncClient, Client, LocalServer
from skyhold.v1 import control_service_pb2 as pb

MODES = ("raw-stream", "stream", "aio-stream", "unary", "batch", "batch-stream", "formation")
# Each mode measured against another of the same round, and which.
BASELINE_OF = {"stream": "raw-stream", "aio-stream": "raw-stream", "formation": "batch-stream"}
DT = 0.001
TABLE = 1000


def inputs(index: int) -> list[tuple]:
    """(attitude, reference, gyro, airspeed) for TABLE steps of one session."""
    rows = []
    for k in range(TABLE):
        t = (k + 1) * DT + 0.37 * index
        ref = (0.2 * math.sin(0.5 * t), 0.1 * math.sin(0.3 * t), 0.05 * math.sin(0.2 * t))
        w = 0.01 * math.sin(7.0 * t)
        att = (ref[0] + w, ref[1] - 0.5 * w, ref[2] + 0.25 * w)
        rate = 0.07 * math.cos(7.0 * t)
        gyro = (0.1 * math.cos(0.5 * t) + rate, 0.03 * math.cos(0.3 * t) - rate, 0.5 * rate)
        rows.append((att, ref, gyro, 22.0 + math.sin(0.1 * t)))
    return rows


def percentiles(samples_ns: list[int]) -> dict[str, float]:
    ordered = sorted(samples_ns)
    if not ordered:
        return {"p50": 0.0, "p90": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0}

    def at(q: float) -> float:
        return ordered[min(len(ordered) - 1, int(q * len(ordered)))] / 1000.0

    return {"p50": at(0.50), "p90": at(0.90), "p99": at(0.99), "p999": at(0.999), "max": ordered[-1] / 1000.0}


def closed_loop(step: Callable[[int], int], warmup: float, duration: float) -> tuple[int, list[int], float, float]:
    """Runs `step(k)` (returns the session-steps it did) back to back.
    Returns (session-steps, per-call latencies ns, wall s, CPU s) of the measured part."""
    k = 0
    end_warmup = time.perf_counter() + warmup
    while time.perf_counter() < end_warmup:
        step(k)
        k += 1
    latencies: list[int] = []
    steps = 0
    cpu0, start = time.process_time(), time.perf_counter()
    end = start + duration
    now = start
    while now < end:
        t0 = time.perf_counter_ns()
        steps += step(k)
        latencies.append(time.perf_counter_ns() - t0)
        k += 1
        now = time.perf_counter()
    return steps, latencies, now - start, time.process_time() - cpu0


async def aio_closed_loop(address: str, warmup: float, duration: float) -> tuple[int, list[int], float, float]:
    """`closed_loop` for the asyncio client's session stream."""
    table = inputs(0)
    async with AsyncClient(address, timeout=30.0) as client:
        session = await client.create_session("composite")
        try:
            async with session.stream() as stream:
                k = 0
                end_warmup = time.perf_counter() + warmup
                while time.perf_counter() < end_warmup:
                    att, ref, gyro, airspeed = table[k % TABLE]
                    (await stream.step(DT, att, ref, gyro=gyro, airspeed=airspeed)).command
                    k += 1
                latencies: list[int] = []
                cpu0, start = time.process_time(), time.perf_counter()
                end = start + duration
                now = start
                while now < end:
                    att, ref, gyro, airspeed = table[k % TABLE]
                    t0 = time.perf_counter_ns()
                    (await stream.step(DT, att, ref, gyro=gyro, airspeed=airspeed)).command
                    latencies.append(time.perf_counter_ns() - t0)
                    k += 1
                    now = time.perf_counter()
                return len(latencies), latencies, now - start, time.process_time() - cpu0
        finally:
            await session.delete()


def record(mode: str, sessions: int, steps: int, latencies: list[int], wall: float, cpu: float) -> dict:
    return {
        "mode": f"python-{mode}",
        "sessions": sessions,
        "batch_size": sessions,
        "rate_hz": 0,
        "duration_s": wall,
        "throughput_steps_per_s": steps / wall,
        "throughput_messages_per_s": len(latencies) / wall,
        "steps": steps,
        "messages": len(latencies),
        "latency_us": percentiles(latencies),
        "cpu": {"client_pct": 100.0 * cpu / wall},
    }


def run_mode(client: Client, mode: str, batch_size: int, warmup: float, duration: float) -> dict:
    if mode == "aio-stream":
        steps, latencies, wall, cpu = asyncio.run(aio_closed_loop(client.address, warmup, duration))
        return record(mode, 1, steps, latencies, wall, cpu)
    sessions = batch_size if mode.startswith("batch") or mode == "formation" else 1
    created = [client.create_session("composite") for _ in range(sessions)]
    tables = [inputs(i) for i in range(sessions)]
    cleanup: list[Callable[[], None]] = []
    try:
        if mode == "stream":
            stream = created[0].stream()
            cleanup.append(stream.close)
            table = tables[0]

            def step(k: int) -> int:
                att, ref, gyro, airspeed = table[k % TABLE]
                stream.step(DT, att, ref, gyro=gyro, airspeed=airspeed).command
                return 1

        elif mode == "raw-stream":
            requests: queue.SimpleQueue = queue.SimpleQueue()
            end_marker = object()
            call = client.stub.StepStream(iter(requests.get, end_marker), metadata=client.metadata)
            cleanup.append(lambda: (requests.put(end_marker), call.cancel()))
            session_id, table = created[0].session_id, tables[0]
            sequence = created[0].next_sequence

            def step(k: int) -> int:
                att, ref, gyro, airspeed = table[k % TABLE]
                message = pb.StepStreamRequest()
                request = message.step
                request.session_id = session_id
                request.sequence = sequence + k
                request.dt = DT
                a = request.attitude
                a.roll, a.pitch, a.yaw = att
                r = request.reference
                r.roll, r.pitch, r.yaw = ref
                g = request.gyro
                g.p, g.q, g.r = gyro
                request.airspeed = airspeed
                requests.put(message)
                response = next(call)
                if response.WhichOneof("result") != "step":
                    raise RuntimeError(f"step error: {response.error.message}")
                command = response.step.command
                (command.aileron, command.elevator, command.rudder)
                return 1

        elif mode == "unary":
            session, table = created[0], tables[0]

            def step(k: int) -> int:
                att, ref, gyro, airspeed = table[k % TABLE]
                session.step(DT, att, ref, gyro=gyro, airspeed=airspeed).command
                return 1

        elif mode == "formation":
            formation = client.formation(created)
            cleanup.append(formation.close)
            # (TABLE, sessions, 3) arrays, as a vectorised simulator holds its state.
            att = np.array([[t[k][0] for t in tables] for k in range(TABLE)])
            ref = np.array([[t[k][1] for t in tables] for k in range(TABLE)])
            gyro = np.array([[t[k][2] for t in tables] for k in range(TABLE)])
            airspeed = np.array([[t[k][3] for t in tables] for k in range(TABLE)])

            def step(k: int) -> int:
                i = k % TABLE
                answer = formation.step(DT, att[i], ref[i], gyro=gyro[i], airspeed=airspeed[i])
                if answer.errors:
                    answer.raise_for_errors()
                answer.command
                return len(answer.command)

        else:
            batch_stream = client.batch_stream() if mode == "batch-stream" else None
            if batch_stream is not None:
                cleanup.append(batch_stream.close)
            send = batch_stream.step_batch if batch_stream is not None else client.step_batch

            def step(k: int) -> int:
                requests = []
                for session, table in zip(created, tables):
                    att, ref, gyro, airspeed = table[k % TABLE]
                    requests.append(session.request(DT, att, ref, gyro=gyro, airspeed=airspeed))
                results = send(requests)
                for result in results:
                    result.command
                return len(results)

        steps, latencies, wall, cpu = closed_loop(step, warmup, duration)
    finally:
        for close in cleanup:
            close()
        for session in created:
            session.delete()
    return record(mode, sessions, steps, latencies, wall, cpu)


def compare(record: dict, floor: dict) -> None:
    """Adds the ratios of a record to its baseline of the same round (`BASELINE_OF`)."""
    lat, base = record["latency_us"], floor["latency_us"]
    record["baseline"] = floor["mode"]
    record["ratio_to_baseline"] = {
        "p50": lat["p50"] / base["p50"] if base["p50"] else None,
        "p99": lat["p99"] / base["p99"] if base["p99"] else None,
        "throughput": record["throughput_steps_per_s"] / floor["throughput_steps_per_s"],
    }


def table(records: list[dict]) -> str:
    lines = [
        f"{'mode':<20} {'sessions':>8} {'p50 us':>9} {'p99 us':>9} {'max us':>9} {'steps/s':>10} {'cli cpu':>7}"
        f" {'p50/base':>8} {'tput/base':>8}"
    ]
    for r in records:
        lat = r["latency_us"]
        ratio = r.get("ratio_to_baseline")
        ratios = f" {ratio['p50']:>7.2f}x {ratio['throughput']:>7.2f}x" if ratio else ""
        lines.append(
            f"{r['mode']:<20} {r['sessions']:>8} {lat['p50']:>9.1f} {lat['p99']:>9.1f} {lat['max']:>9.1f} "
            f"{r['throughput_steps_per_s']:>10.0f} {r['cpu']['client_pct']:>6.0f}%{ratios}"
        )
    return "\n".join(lines)


def summary(records: list[dict]) -> str:
    """Medians over the rounds of each mode's steps/s and ratios to its round's floor."""
    lines = []
    for mode in dict.fromkeys(r["mode"] for r in records):
        rows = [r for r in records if r["mode"] == mode]
        line = f"{mode}: median of {len(rows)} rounds {statistics.median(r['throughput_steps_per_s'] for r in rows):.0f} steps/s"
        ratios = [r["ratio_to_baseline"] for r in rows if "ratio_to_baseline" in r]
        if ratios:
            p50 = statistics.median(x["p50"] for x in ratios if x["p50"] is not None)
            tput = statistics.median(x["throughput"] for x in ratios)
            line += f", p50/base {p50:.2f}x, tput/base {tput:.2f}x"
        lines.append(line)
    return "\n".join(lines)


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--address", help="HOST:PORT of a running server (default: start one on loopback)")
    parser.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    parser.add_argument("--duration", type=float, default=5.0, help="measured seconds per mode")
    parser.add_argument("--warmup", type=float, default=1.0, help="seconds before measuring")
    parser.add_argument("--batch-size", type=int, default=1000, help="sessions per batch")
    parser.add_argument("--repeat", type=int, default=1, help="rounds of all the modes, each with its own floor")
    parser.add_argument("--json", help="write the records to this file")
    args = parser.parse_args(argv)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = [m for m in modes if m not in MODES]
    if unknown or not modes:
        parser.error(f"--modes: unknown {unknown} (expected {', '.join(MODES)})")
    if args.batch_size < 1 or args.duration <= 0 or args.warmup < 0 or args.repeat < 1:
        parser.error("--batch-size and --repeat must be >= 1, --duration > 0 and --warmup >= 0")
    for mode, base in BASELINE_OF.items():
        if mode in modes and base not in modes:
            modes.insert(modes.index(mode), base)

    server = None if args.address else LocalServer().start()
    address = args.address or server.address
    records = []
    try:
        with Client(address, timeout=30.0) as client:
            for _ in range(args.repeat):
                done: dict[str, dict] = {}
                for mode in modes:
                    record = run_mode(client, mode, args.batch_size, args.warmup, args.duration)
                    base = done.get(BASELINE_OF.get(mode, ""))
                    if base is not None:
                        compare(record, base)
                    done[mode] = record
                    records.append(record)
                    print(f"python bench: {mode} done", file=sys.stderr)
    finally:
        if server is not None:
            server.stop()
    for record in records:
        record["python"] = platform.python_version()
        record["grpcio"] = grpc.__version__
    print(table(records))
    if args.repeat > 1:
        print(summary(records))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(records, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
