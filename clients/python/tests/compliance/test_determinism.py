"""Lockstep determinism: the same configuration and the same requests give
bit-identical responses (all but compute_time_ns), unary, streamed or batched."""

import math

import pytest

from compliance_support import comparable, request_for, scripted_inputs
from skyhold.v1 import control_service_pb2 as pb


def _run_unary(client, session_id, steps):
    return [client.stub.Step(request_for(session_id, i + 1, s), timeout=client.timeout, metadata=client.metadata) for i, s in enumerate(steps)]


def _run_stream(client, session_id, steps):
    requests = (pb.StepStreamRequest(step=request_for(session_id, i + 1, s)) for i, s in enumerate(steps))
    return [r.step for r in client.stub.StepStream(requests, timeout=60, metadata=client.metadata)]


def _run_batch(client, session_id, steps):
    out = []
    for i, s in enumerate(steps):
        response = client.stub.StepBatch(
            pb.StepBatchRequest(steps=[request_for(session_id, i + 1, s)]), timeout=client.timeout, metadata=client.metadata
        )
        out.append(response.results[0].step)
    return out


def _run_batch_stream(client, session_id, steps):
    requests = (
        pb.StepBatchStreamRequest(batch=pb.StepBatchRequest(steps=[request_for(session_id, i + 1, s)]))
        for i, s in enumerate(steps)
    )
    return [r.batch.results[0].step for r in client.stub.StepBatchStream(requests, timeout=60, metadata=client.metadata)]


@pytest.mark.parametrize("kind", ["composite", "backstepping", "cascade"])
def test_unary_stream_and_batch_give_the_same_bits(client, sessions, kind):
    steps = scripted_inputs(150, seed=11)
    runs = {}
    for name, run in [("unary", _run_unary), ("stream", _run_stream), ("batch", _run_batch), ("batch_stream", _run_batch_stream)]:
        runs[name] = run(client, sessions(kind).session_id, steps)
    reference = [comparable(r) for r in runs["unary"]]
    assert len(reference) == len(steps)
    for name, responses in runs.items():
        assert [comparable(r) for r in responses] == reference, f"{name} differs from unary"
    last = runs["unary"][-1]
    values = [last.command.aileron, last.command.elevator, last.command.rudder, last.tracking_error.roll]
    assert all(math.isfinite(v) for v in values)


def test_a_second_run_gives_the_same_bits(client, sessions):
    steps = scripted_inputs(100, seed=5)
    config = {"tracking": {"ke1": {"roll": 5.5}}}
    first = _run_unary(client, sessions("composite", config=config).session_id, steps)
    second = _run_unary(client, sessions("composite", config=config).session_id, steps)
    assert [comparable(r) for r in first] == [comparable(r) for r in second]


def test_inputs_without_gyro_or_airspeed_are_deterministic_too(client, sessions):
    steps = [dict(s, airspeed=None) for s in scripted_inputs(60, seed=9, gyro=False)]
    a = _run_stream(client, sessions("composite").session_id, steps)
    b = _run_unary(client, sessions("composite").session_id, steps)
    assert [comparable(r) for r in a] == [comparable(r) for r in b]
    assert not a[-1].fault_observable, "without a rate gyro the sensor fault is not observable"


def test_with_gyro_the_fault_is_observable(sessions):
    session = sessions("composite")
    result = None
    for step in scripted_inputs(3):
        result = session.step(**step)
    assert result.fault_observable


def test_different_inputs_give_different_commands(client, sessions):
    steps = scripted_inputs(20, seed=1)
    other = [dict(s, reference=(s["reference"][0] + 0.1, s["reference"][1], s["reference"][2])) for s in steps]
    a = _run_unary(client, sessions("composite").session_id, steps)
    b = _run_unary(client, sessions("composite").session_id, other)
    assert comparable(a[-1]) != comparable(b[-1])
