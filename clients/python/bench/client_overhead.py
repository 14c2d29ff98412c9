"""The client's own Python time per stream step, without a server.

    .venv/bin/python clients/python/bench/client_overhead.py

`bench_client.py` measures steps against a real server, where grpcio's
thread handoffs dominate and a shared machine moves every figure by 10 to
20%. This measures only what `SessionStream.step` adds on top of them:
building the request, the lockstep exchange and the result (reading its
`command`), with grpcio's call replaced by one that answers at once from a
prepared response. It also times the same work written against the
generated stub alone (fill the message in place, read the three command
values), the floor of the client's share. Both run hot in one thread, so
they are lower bounds of the cost in a real loop, where caches are cold
after every thread handoff.
"""

from __future__ import annotations

import argparse
import sys
import timeit
from typing import Any

from skyhold import RetryPolicy
from skyhold.client import Client, Session
from skyhold.result import SessionInfo
from skyhold.stream import SessionStream
from skyhold.v1 import control_service_pb2 as pb

ATT, REF, GYRO = (0.1, 0.2, 0.3), (0.1, 0.2, 0.31), (0.01, 0.02, 0.03)


def response() -> pb.StepStreamResponse:
    """A full composite-sized answer: every field set, as the server sends it."""
    message = pb.StepStreamResponse()
    step = message.step
    step.session_id, step.step_index, step.compute_time_ns, step.fault_observable = "s", 1, 1000, True
    for surfaces in (step.command, step.unsaturated_command, step.estimates.effectiveness.p,
                     step.estimates.effectiveness.q, step.estimates.effectiveness.r):
        surfaces.aileron, surfaces.elevator, surfaces.rudder = 0.01, -0.02, 0.03
    e = step.estimates
    for angles in (e.attitude, e.sensor_fault, e.kinematic_disturbance, e.auxiliary.zeta1, step.tracking_error):
        angles.roll, angles.pitch, angles.yaw = 0.1, 0.2, 0.3
    for rates in (e.rates, e.dynamic_disturbance, e.auxiliary.zeta2):
        rates.p, rates.q, rates.r = 0.4, 0.5, 0.6
    step.saturated.aileron = True
    return message


class _InstantCall:
    """Stands in for grpcio's stream call: answers each request at once."""

    def __init__(self, requests: Any, answer: pb.StepStreamResponse) -> None:
        self._next_request = requests.__next__
        self._answer = answer

    def __next__(self) -> pb.StepStreamResponse:
        self._answer.step.sequence = self._next_request().step.sequence
        return self._answer

    def initial_metadata(self) -> tuple[()]:
        return ()

    def cancel(self) -> None:
        pass

    def add_done_callback(self, callback: Any) -> None:
        callback(self)


class _Stub:
    def __init__(self, answer: pb.StepStreamResponse) -> None:
        self._answer = answer

    def StepStream(self, requests: Any, **_: Any) -> _InstantCall:  # noqa: N802 (the stub's name)
        return _InstantCall(requests, self._answer)


def _client(answer: pb.StepStreamResponse) -> Client:
    """A real `Client` whose stub answers at once: its channel, to a port
    nobody listens on, is never used (grpcio connects on the first call)."""
    client = Client("127.0.0.1:9", retry=RetryPolicy())
    client.stub = _Stub(answer)  # type: ignore[assignment]
    return client


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20000, help="steps per timing")
    parser.add_argument("--repeat", type=int, default=5, help="timings; the fastest is reported")
    args = parser.parse_args(argv)

    answer = response()
    client = _client(answer)
    session = Session(client, SessionInfo("s", "composite", "default", {}, 0, 0, pb.SessionInfo(session_id="s")))
    stream = SessionStream(session)

    def client_step() -> None:
        stream.step(0.001, ATT, REF, gyro=GYRO, airspeed=22.0).command

    sequence = [0]

    def stub_step() -> None:
        sequence[0] += 1
        message = pb.StepStreamRequest()
        request = message.step
        request.session_id, request.sequence, request.dt = "s", sequence[0], 0.001
        a = request.attitude
        a.roll, a.pitch, a.yaw = ATT
        r = request.reference
        r.roll, r.pitch, r.yaw = REF
        g = request.gyro
        g.p, g.q, g.r = GYRO
        request.airspeed = 22.0
        answer.step.sequence = message.step.sequence
        if answer.WhichOneof("result") != "step":
            raise RuntimeError("unexpected answer")
        c = answer.step.command
        (c.aileron, c.elevator, c.rudder)

    try:
        timings = {}
        for name, step in (("stub", stub_step), ("client", client_step)):
            step()
            timings[name] = min(timeit.repeat(step, number=args.steps, repeat=args.repeat)) / args.steps * 1e6
    finally:
        stream.close()
        client.close()
    print(f"generated stub alone   {timings['stub']:6.2f} us/step")
    print(f"SessionStream.step     {timings['client']:6.2f} us/step")
    print(f"client's own share     {timings['client'] - timings['stub']:6.2f} us/step")
    return 0


if __name__ == "__main__":
    sys.exit(main())
