"""StepStream: exactly one response per request, in order, with errors in
their place and the stream going on (dm_env_rpc's Process rule)."""

import grpc
import pytest

import skyhold

from compliance_support import request_for, scripted_inputs, unique_id
from skyhold.v1 import control_service_pb2 as pb


def test_pipelined_requests_get_one_response_each_in_order(client, sessions):
    a, b, c = sessions("composite"), sessions("backstepping"), sessions("cascade")
    steps = scripted_inputs(40)
    requests, expect = [], []
    sequence = {a.session_id: 0, b.session_id: 0, c.session_id: 0}
    for i, step in enumerate(steps):
        target = (a, b, c)[i % 3].session_id
        sequence[target] += 1
        if i % 7 == 3:
            bad = dict(step, dt=0.0)
            requests.append(request_for(target, sequence[target], bad))
            expect.append(("error", grpc.StatusCode.INVALID_ARGUMENT, "dt"))
        elif i % 11 == 5:
            requests.append(request_for(unique_id("missing"), 1, step))
            expect.append(("error", grpc.StatusCode.NOT_FOUND, None))
        else:
            requests.append(request_for(target, sequence[target], step))
            expect.append(("step", target, sequence[target]))

    # All requests are written before any response is read.
    responses = list(
        client.stub.StepStream(
            (pb.StepStreamRequest(step=r) for r in requests), timeout=30, metadata=client.metadata
        )
    )
    assert len(responses) == len(requests)
    for index, (response, expected) in enumerate(zip(responses, expect)):
        which = response.WhichOneof("result")
        assert which == expected[0], f"response {index}: {response}"
        if which == "step":
            assert (response.step.session_id, response.step.sequence) == expected[1:], f"response {index}"
        else:
            assert response.error.code == expected[1].value[0], f"response {index}: {response.error}"
            if expected[2] is not None:
                assert expected[2] in [v.field for v in response.error.field_violations], response.error


def test_step_index_counts_only_accepted_steps_on_a_stream(sessions):
    session = sessions("composite")
    results = []
    with session.stream() as stream:
        for i, step in enumerate(scripted_inputs(30)):
            if i % 10 == 9:
                with pytest.raises(skyhold.InvalidArgument):
                    stream.step(**dict(step, dt=-1.0))
                continue
            results.append(stream.step(**step))
    assert [r.step_index for r in results] == list(range(1, len(results) + 1))
    assert session.get().step_count == len(results)


def test_a_stream_may_carry_several_sessions(client, sessions):
    a, b = sessions("composite"), sessions("composite")
    with client.stream() as stream:
        for step in scripted_inputs(10):
            ra = stream.step(a, **step)
            rb = stream.step(b, **step)
            assert (ra.session_id, rb.session_id) == (a.session_id, b.session_id)
            assert ra.step_index == rb.step_index
            assert ra == type(ra).from_proto(_renamed(rb.raw, a.session_id))


def test_batch_answers_one_result_per_step_in_order(client, sessions):
    group = [sessions(kind) for kind in ("composite", "backstepping", "cascade", "composite")]
    for step in scripted_inputs(5):
        results = client.step_batch([s.request(**step) for s in group])
        assert [r.session_id for r in results] == [s.session_id for s in group]
    assert [s.get().step_count for s in group] == [5, 5, 5, 5]
    with client.batch_stream() as stream:
        for step in scripted_inputs(5, seed=3):
            results = stream.step_batch([s.request(**step) for s in reversed(group)])
            assert [r.session_id for r in results] == [s.session_id for s in reversed(group)]
    assert [r.step_index for r in results] == [10, 10, 10, 10]


def _renamed(response, session_id):
    copy = pb.StepResponse()
    copy.CopyFrom(response)
    copy.session_id = session_id
    return copy
