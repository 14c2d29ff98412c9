import grpc
import pytest
from google.protobuf import any_pb2
from google.rpc import error_details_pb2, status_pb2

import skyhold
from skyhold import errors
from skyhold.v1 import types_pb2


def _trailer(*details):
    status = status_pb2.Status(code=3, message="bad")
    for detail in details:
        packed = any_pb2.Any()
        packed.Pack(detail)
        status.details.append(packed)
    return (("other", "x"), (errors.STATUS_DETAILS_KEY, status.SerializeToString()))


class FakeRpcError(grpc.RpcError):
    def __init__(self, code, details, trailers=()):
        self._code, self._details, self._trailers = code, details, trailers

    def code(self):
        return self._code

    def details(self):
        return self._details

    def trailing_metadata(self):
        return self._trailers


def test_bad_request_violations_are_parsed_in_order():
    bad = error_details_pb2.BadRequest()
    bad.field_violations.add(field="attitude.roll", description="must be finite")
    bad.field_violations.add(field="dt", description="must be positive")
    exc = errors.from_rpc_error(FakeRpcError(grpc.StatusCode.INVALID_ARGUMENT, "invalid step", _trailer(bad)))
    assert isinstance(exc, skyhold.InvalidArgument)
    assert exc.code is grpc.StatusCode.INVALID_ARGUMENT
    assert exc.details == "invalid step"
    assert exc.field_violations == [("attitude.roll", "must be finite"), ("dt", "must be positive")]
    assert exc.fields == ["attitude.roll", "dt"]
    assert exc.field_violations[0].field == "attitude.roll"
    assert "attitude.roll: must be finite" in str(exc)
    assert exc.status is not None and exc.status.message == "bad"


def test_precondition_failures_count_as_field_violations():
    failure = error_details_pb2.PreconditionFailure()
    failure.violations.add(type="SEQUENCE", subject="sequence", description="3 is below the last accepted 5")
    exc = errors.from_rpc_error(FakeRpcError(grpc.StatusCode.FAILED_PRECONDITION, "backwards", _trailer(failure)))
    assert isinstance(exc, skyhold.FailedPrecondition)
    assert exc.field_violations == [("sequence", "3 is below the last accepted 5")]


def test_errors_without_details_still_carry_code_and_message():
    exc = errors.from_rpc_error(FakeRpcError(grpc.StatusCode.NOT_FOUND, "session 'x' not found"))
    assert isinstance(exc, skyhold.NotFound) and isinstance(exc, skyhold.SkyholdError)
    assert exc.field_violations == [] and exc.status is None


def test_a_garbled_trailer_does_not_hide_the_error():
    exc = errors.from_rpc_error(
        FakeRpcError(grpc.StatusCode.INVALID_ARGUMENT, "x", ((errors.STATUS_DETAILS_KEY, b"\xff\xff\xff"),))
    )
    assert isinstance(exc, skyhold.InvalidArgument) and exc.status is None


@pytest.mark.parametrize(
    "code, cls",
    [
        (grpc.StatusCode.INVALID_ARGUMENT, skyhold.InvalidArgument),
        (grpc.StatusCode.NOT_FOUND, skyhold.NotFound),
        (grpc.StatusCode.ALREADY_EXISTS, skyhold.AlreadyExists),
        (grpc.StatusCode.RESOURCE_EXHAUSTED, skyhold.ResourceExhausted),
        (grpc.StatusCode.FAILED_PRECONDITION, skyhold.FailedPrecondition),
        (grpc.StatusCode.UNAVAILABLE, skyhold.Unavailable),
        (grpc.StatusCode.DEADLINE_EXCEEDED, skyhold.DeadlineExceeded),
        (grpc.StatusCode.UNAUTHENTICATED, skyhold.Unauthenticated),
        (grpc.StatusCode.DATA_LOSS, skyhold.SkyholdError),
    ],
)
def test_each_code_has_its_class(code, cls):
    exc = errors.from_rpc_error(FakeRpcError(code, "m"))
    assert type(exc) is cls and exc.code is code


def test_step_errors_map_to_the_same_classes():
    item = types_pb2.StepError(code=3, message="invalid step")
    item.field_violations.add(field="dt", description="must be positive")
    exc = errors.from_step_error(item, index=4)
    assert isinstance(exc, skyhold.InvalidArgument)
    assert exc.field_violations == [("dt", "must be positive")] and exc.index == 4
    assert str(exc).startswith("item 4: INVALID_ARGUMENT")
    assert isinstance(errors.from_step_error(types_pb2.StepError(code=5)), skyhold.NotFound)
    assert type(errors.from_step_error(types_pb2.StepError(code=999))) is skyhold.SkyholdError


def test_a_stream_reset_on_its_way_reads_as_unavailable_and_other_errors_as_they_are():
    reset = FakeRpcError(grpc.StatusCode.INTERNAL, "Stream removed (RST_STREAM (Received RST_STREAM with error code 2))")
    assert isinstance(errors.from_stream_error(reset), skyhold.Unavailable)
    assert "reset on its way" in str(errors.from_stream_error(reset))
    internal = FakeRpcError(grpc.StatusCode.INTERNAL, "the server failed")
    assert isinstance(errors.from_stream_error(internal), skyhold.Internal)
    assert isinstance(errors.from_rpc_error(reset), skyhold.Internal)


def test_an_error_names_the_replica_from_its_trailers():
    refused = FakeRpcError(grpc.StatusCode.NOT_FOUND, "no such session", (("x-skyhold-replica", "replica-1"),))
    assert errors.from_rpc_error(refused).replica == "replica-1"
    assert errors.from_rpc_error(FakeRpcError(grpc.StatusCode.UNAVAILABLE, "down")).replica is None


def test_a_retry_delay_is_read_from_retry_info_and_from_a_step_error():
    info = error_details_pb2.RetryInfo()
    info.retry_delay.FromMilliseconds(1500)
    held = "session 'x' is held by replica 'b'"
    exc = errors.from_rpc_error(FakeRpcError(grpc.StatusCode.UNAVAILABLE, held, _trailer(info)))
    assert isinstance(exc, skyhold.Unavailable) and exc.retry_delay == 1.5
    item = types_pb2.StepError(code=grpc.StatusCode.UNAVAILABLE.value[0], message=held)
    item.retry_delay.FromMilliseconds(250)
    assert errors.from_step_error(item).retry_delay == 0.25
    assert errors.from_rpc_error(FakeRpcError(grpc.StatusCode.UNAVAILABLE, "down")).retry_delay is None
