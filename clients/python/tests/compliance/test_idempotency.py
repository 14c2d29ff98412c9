"""Sequence numbers: the last one re-sent is answered from the cache without
stepping; gaps are allowed; going backwards is FAILED_PRECONDITION."""

import grpc
import pytest

import skyhold
from compliance_support import comparable, request_for, scripted_inputs
from skyhold.errors import from_rpc_error
from skyhold.v1 import control_service_pb2 as pb


def _step(client, request):
    try:
        return client.stub.Step(request, timeout=client.timeout, metadata=client.metadata)
    except grpc.RpcError as error:
        raise from_rpc_error(error) from None


def test_resending_the_last_sequence_returns_the_same_response(client, sessions):
    session = sessions("composite")
    steps = scripted_inputs(4)
    for i, step in enumerate(steps[:3]):
        last = _step(client, request_for(session.session_id, i + 1, step))
    again = _step(client, request_for(session.session_id, 3, steps[2]))
    assert comparable(again) == comparable(last)
    assert again.step_index == 3
    info = session.get()
    assert info.step_count == 3 and info.last_sequence == 3
    following = _step(client, request_for(session.session_id, 4, steps[3]))
    assert following.step_index == 4


def test_a_resend_does_not_step_even_with_other_sessions_in_between(client, sessions):
    a, b = sessions("composite"), sessions("composite")
    steps = scripted_inputs(6)
    for i, step in enumerate(steps[:5]):
        _step(client, request_for(a.session_id, i + 1, step))
        _step(client, request_for(b.session_id, i + 1, step))
    first = _step(client, request_for(a.session_id, 5, steps[4]))
    second = _step(client, request_for(a.session_id, 5, steps[4]))
    assert comparable(first) == comparable(second)
    # b never saw a resend: a and b must still be in the same state.
    na = _step(client, request_for(a.session_id, 6, steps[5]))
    nb = _step(client, request_for(b.session_id, 6, steps[5]))
    assert comparable(na) == comparable(nb) and na.step_index == 6


def test_a_resend_on_a_stream_returns_the_cached_response(client, sessions):
    session = sessions("backstepping")
    steps = scripted_inputs(3)
    requests = [request_for(session.session_id, 1, steps[0]), request_for(session.session_id, 2, steps[1]),
                request_for(session.session_id, 2, steps[1]), request_for(session.session_id, 3, steps[2])]
    responses = [r.step for r in client.stub.StepStream((pb.StepStreamRequest(step=r) for r in requests), timeout=30, metadata=client.metadata)]
    assert [r.step_index for r in responses] == [1, 2, 2, 3]
    assert comparable(responses[1]) == comparable(responses[2])


def test_sequence_numbers_may_skip(client, sessions):
    session = sessions("cascade")
    steps = scripted_inputs(3)
    results = [_step(client, request_for(session.session_id, seq, s)) for seq, s in zip((1, 5, 9), steps)]
    assert [r.step_index for r in results] == [1, 2, 3]
    assert [r.sequence for r in results] == [1, 5, 9]
    assert session.get().last_sequence == 9


def test_a_sequence_that_goes_backwards_is_failed_precondition(client, sessions):
    session = sessions("composite")
    steps = scripted_inputs(6)
    for i, step in enumerate(steps[:5]):
        _step(client, request_for(session.session_id, i + 1, step))
    with pytest.raises(skyhold.FailedPrecondition) as caught:
        _step(client, request_for(session.session_id, 3, steps[5]))
    assert "sequence" in caught.value.fields, caught.value
    info = session.get()
    assert info.step_count == 5 and info.last_sequence == 5
    assert _step(client, request_for(session.session_id, 6, steps[5])).step_index == 6


def test_sequence_zero_is_invalid(client, sessions):
    session = sessions("composite")
    with pytest.raises(skyhold.InvalidArgument) as caught:
        _step(client, request_for(session.session_id, 0, scripted_inputs(1)[0]))
    assert "sequence" in caught.value.fields, caught.value
    assert session.get().step_count == 0


def test_the_client_retry_reuses_the_sequence(client, sessions):
    session = sessions("composite")
    step = scripted_inputs(1)[0]
    request = session.request(**step)
    first = client.send_step(request)
    retried = client.send_step(request)  # what a retry after a lost answer sends
    assert first == retried and session.get().step_count == 1


def test_durable_sequence_never_runs_ahead_and_never_goes_back(client, sessions):
    """A server with a state store says how far each session is committed:
    never past the step answered, never lower than it said before (a server
    in memory only leaves it unset)."""
    session = sessions("composite")
    durable = 0
    for i, step in enumerate(scripted_inputs(20)):
        answer = _step(client, request_for(session.session_id, i + 1, step))
        if not answer.HasField("durable_sequence"):
            continue
        assert answer.durable_sequence <= answer.sequence
        assert answer.durable_sequence >= durable
        durable = answer.durable_sequence


def test_a_session_behind_the_client_refuses_with_previous_sequence(client, sessions):
    """`previous_sequence` past the session's last accepted sequence (what a
    client sees after a restart that lost steps) is FAILED_PRECONDITION on
    `previous_sequence`, and the session is left as it was."""
    session = sessions("composite")
    steps = scripted_inputs(3)
    _step(client, request_for(session.session_id, 1, steps[0]))
    ahead = request_for(session.session_id, 3, steps[2])
    ahead.previous_sequence = 2
    with pytest.raises(skyhold.FailedPrecondition) as caught:
        _step(client, ahead)
    assert "previous_sequence" in caught.value.fields
    assert session.get().last_sequence == 1
    following = request_for(session.session_id, 2, steps[1])
    following.previous_sequence = 1
    assert _step(client, following).step_index == 2
