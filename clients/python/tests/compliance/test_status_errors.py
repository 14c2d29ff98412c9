"""Every contract error answers with its status code and names the exact
field; a rejected request leaves the session exactly as it was."""

import math

import grpc
import pytest

import skyhold
from compliance_support import comparable, max_dt, request_for, scripted_inputs, unique_id
from skyhold import LocalServer, Client
from skyhold.errors import from_rpc_error
from skyhold.v1 import control_service_pb2 as pb

NAN, INF = math.nan, math.inf


def _step(client, request):
    try:
        return client.stub.Step(request, timeout=client.timeout, metadata=client.metadata)
    except grpc.RpcError as error:
        raise from_rpc_error(error) from None


def _bad_steps(limit):
    """(name, change to a valid step, field the server must name)."""
    base = scripted_inputs(1)[0]
    return [
        ("nan attitude", dict(base, attitude=(NAN, 0.0, 0.0)), "attitude.roll"),
        ("infinite attitude", dict(base, attitude=(0.0, INF, 0.0)), "attitude.pitch"),
        ("nan reference", dict(base, reference=(0.0, 0.0, NAN)), "reference.yaw"),
        ("nan gyro", dict(base, gyro=(0.0, NAN, 0.0)), "gyro.q"),
        ("infinite airspeed", dict(base, airspeed=INF), "airspeed"),
        ("nan reference rate", dict(base, reference_rates=(0.0, NAN, 0.0)), "reference_rates.pitch"),
        ("zero dt", dict(base, dt=0.0), "dt"),
        ("negative dt", dict(base, dt=-0.01), "dt"),
        ("nan dt", dict(base, dt=NAN), "dt"),
        ("dt above max_dt", dict(base, dt=(limit or 1.0) * 2 + 1.0), "dt"),
    ]


@pytest.mark.parametrize("index", range(10), ids=[case[0] for case in _bad_steps(1.0)])
def test_invalid_steps_name_their_field_and_change_nothing(client, sessions, index):
    victim, twin = sessions("composite"), sessions("composite")
    name, bad, field = _bad_steps(max_dt(victim))[index]
    steps = scripted_inputs(4)
    for i, step in enumerate(steps[:3]):
        _step(client, request_for(victim.session_id, i + 1, step))
        _step(client, request_for(twin.session_id, i + 1, step))

    with pytest.raises(skyhold.InvalidArgument) as caught:
        _step(client, request_for(victim.session_id, 4, bad))
    assert field in caught.value.fields, f"{name}: {caught.value}"
    assert caught.value.code == grpc.StatusCode.INVALID_ARGUMENT

    info = victim.get()
    assert (info.step_count, info.last_sequence) == (3, 3), name
    after = _step(client, request_for(victim.session_id, 4, steps[3]))
    reference = _step(client, request_for(twin.session_id, 4, steps[3]))
    assert comparable(after) == comparable(reference), f"{name} changed the session's state"


def test_invalid_stream_and_batch_items_carry_the_same_code_and_field(client, sessions):
    session = sessions("composite")
    bad = request_for(session.session_id, 1, dict(scripted_inputs(1)[0], dt=0.0))
    stream = list(client.stub.StepStream(iter([pb.StepStreamRequest(step=bad)]), timeout=10, metadata=client.metadata))
    assert stream[0].WhichOneof("result") == "error"
    assert stream[0].error.code == grpc.StatusCode.INVALID_ARGUMENT.value[0]
    assert "dt" in [v.field for v in stream[0].error.field_violations]
    batch = client.stub.StepBatch(pb.StepBatchRequest(steps=[bad]), timeout=10, metadata=client.metadata)
    assert batch.results[0].WhichOneof("result") == "error"
    assert batch.results[0].error.code == grpc.StatusCode.INVALID_ARGUMENT.value[0]
    assert any(v.field.endswith("dt") for v in batch.results[0].error.field_violations), batch.results[0].error
    with pytest.raises(skyhold.InvalidArgument) as caught:
        with session.stream() as typed:
            typed.step(**dict(scripted_inputs(1)[0], dt=0.0))
    assert "dt" in caught.value.fields


def test_one_bad_item_does_not_stop_the_batch(client, sessions):
    good, bad = sessions("composite"), sessions("composite")
    step = scripted_inputs(1)[0]
    results = client.step_batch([good.request(**step), bad.request(**dict(step, dt=-1.0))], return_errors=True)
    assert results[0].step_index == 1
    assert isinstance(results[1], skyhold.InvalidArgument)
    assert good.get().step_count == 1 and bad.get().step_count == 0


def test_a_session_twice_in_one_batch_is_refused(client, sessions):
    session = sessions("composite")
    steps = scripted_inputs(2)
    requests = [request_for(session.session_id, 1, steps[0]), request_for(session.session_id, 2, steps[1])]
    try:
        response = client.stub.StepBatch(pb.StepBatchRequest(steps=requests), timeout=10, metadata=client.metadata)
    except grpc.RpcError as error:
        assert error.code() == grpc.StatusCode.INVALID_ARGUMENT
    else:
        codes = [r.error.code for r in response.results if r.WhichOneof("result") == "error"]
        assert grpc.StatusCode.INVALID_ARGUMENT.value[0] in codes, response
    assert session.get().step_count <= 1


CONFIG_ERRORS = [
    ("composite", {"tracking": {"ke1": {"roll": -1.0}}}, "config.composite.tracking.ke1.roll"),
    ("composite", {"tracking": {"ke2": {"yaw": 0.0}}}, "config.composite.tracking.ke2.yaw"),
    ("composite", {"tracking": {"ke1": {"pitch": NAN}}}, "config.composite.tracking.ke1.pitch"),
    ("composite", {"surfaces": {"aileron": {"min": 0.3, "max": -0.3}}}, "config.composite.surfaces.aileron"),
    ("composite", {"max_dt": -0.1}, "config.composite.max_dt"),
    ("backstepping", {"ke1": {"pitch": -2.0}}, "config.backstepping.ke1.pitch"),
    ("backstepping", {"surfaces": {"rudder": {"min": 0.5, "max": 0.1}}}, "config.backstepping.surfaces.rudder"),
    ("cascade", {"roll_time_constant": -0.5}, "config.cascade.roll_time_constant"),
]


@pytest.mark.parametrize("kind, config, field", CONFIG_ERRORS, ids=[c[2] for c in CONFIG_ERRORS])
def test_invalid_configs_name_their_field(client, kind, config, field):
    session_id = unique_id("badconfig")
    with pytest.raises(skyhold.InvalidArgument) as caught:
        client.create_session(kind, session_id=session_id, config=config)
    assert any(f == field or f.startswith(field + ".") for f in caught.value.fields), caught.value
    with pytest.raises(skyhold.NotFound):
        client.session_info(session_id)


@pytest.mark.parametrize(
    "request_fields, field",
    [
        (dict(kind=pb.CONTROLLER_KIND_UNSPECIFIED), "kind"),
        (dict(kind=pb.CONTROLLER_KIND_COMPOSITE, preset="no-such-preset"), "preset"),
        (dict(kind=pb.CONTROLLER_KIND_CASCADE, preset="paper"), "preset"),
        (dict(kind=pb.CONTROLLER_KIND_COMPOSITE, session_id="has space"), "session_id"),
        (dict(kind=pb.CONTROLLER_KIND_COMPOSITE, session_id="x" * 129), "session_id"),
    ],
    ids=["kind unspecified", "unknown preset", "paper is composite only", "bad id characters", "id too long"],
)
def test_invalid_create_requests_name_their_field(client, request_fields, field):
    with pytest.raises(skyhold.InvalidArgument) as caught:
        try:
            client.stub.CreateSession(pb.CreateSessionRequest(**request_fields), timeout=10, metadata=client.metadata)
        except grpc.RpcError as error:
            raise from_rpc_error(error) from None
    assert field in caught.value.fields, caught.value


def test_a_config_of_another_kind_is_refused(client):
    request = pb.CreateSessionRequest(kind=pb.CONTROLLER_KIND_COMPOSITE, session_id=unique_id("mismatch"))
    request.config.cascade.roll_time_constant = 0.5
    with pytest.raises(skyhold.InvalidArgument) as caught:
        try:
            client.stub.CreateSession(request, timeout=10, metadata=client.metadata)
        except grpc.RpcError as error:
            raise from_rpc_error(error) from None
    assert any(f.startswith("config") for f in caught.value.fields), caught.value


def test_unknown_sessions_are_not_found(client):
    missing = unique_id("missing")
    for call in (
        lambda: client.session_info(missing),
        lambda: client.reset_session(missing),
        lambda: client.delete_session(missing),
        lambda: _step(client, request_for(missing, 1, scripted_inputs(1)[0])),
    ):
        with pytest.raises(skyhold.NotFound):
            call()


def test_a_duplicate_id_already_exists(client, sessions):
    session = sessions("composite")
    with pytest.raises(skyhold.AlreadyExists):
        client.create_session("cascade", session_id=session.session_id)
    assert client.session_info(session.session_id).kind == "composite"


def test_a_bad_page_token_is_invalid(client):
    with pytest.raises(skyhold.InvalidArgument) as caught:
        try:
            client.stub.ListSessions(pb.ListSessionsRequest(page_token="\x00not-a-token"), timeout=10, metadata=client.metadata)
        except grpc.RpcError as error:
            raise from_rpc_error(error) from None
    assert "page_token" in caught.value.fields, caught.value


def test_sessions_past_the_limit_are_resource_exhausted(request):
    """Needs a server whose session limit is known: the suite starts its own
    with `--max-sessions 3` unless `--address` was given."""
    if request.config.getoption("--address"):
        pytest.skip("the session limit of a server given by --address is unknown")
    with LocalServer(args=["--max-sessions", "3"]) as server, Client(server.address) as client:
        created = [client.create_session("cascade") for _ in range(3)]
        with pytest.raises(skyhold.ResourceExhausted):
            client.create_session("cascade")
        created[0].delete()
        client.create_session("cascade")
