"""Standard grpc.health.v1 and server reflection (v1 and v1alpha), so that
grpcurl and health probes work untouched."""

import grpc
import pytest
from google.protobuf import descriptor_pool
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase

SERVICE = "skyhold.v1.ControlService"


@pytest.fixture(scope="module")
def channel(server_address):
    with grpc.insecure_channel(server_address) as opened:
        yield opened


@pytest.mark.parametrize("service", ["", SERVICE])
def test_health_is_serving(channel, service):
    stub = health_pb2_grpc.HealthStub(channel)
    response = stub.Check(health_pb2.HealthCheckRequest(service=service), timeout=5)
    assert response.status == health_pb2.HealthCheckResponse.SERVING


def test_health_of_an_unknown_service_is_not_found(channel):
    stub = health_pb2_grpc.HealthStub(channel)
    with pytest.raises(grpc.RpcError) as caught:
        stub.Check(health_pb2.HealthCheckRequest(service="no.such.Service"), timeout=5)
    assert caught.value.code() == grpc.StatusCode.NOT_FOUND


def test_health_watch_reports_serving(channel):
    stub = health_pb2_grpc.HealthStub(channel)
    watch = stub.Watch(health_pb2.HealthCheckRequest(service=SERVICE), timeout=5)
    try:
        assert next(watch).status == health_pb2.HealthCheckResponse.SERVING
    finally:
        watch.cancel()


def test_reflection_v1alpha_lists_and_describes_the_service(channel):
    database = ProtoReflectionDescriptorDatabase(channel)
    services = database.get_services()
    assert SERVICE in services, services
    assert "grpc.health.v1.Health" in services, services
    pool = descriptor_pool.DescriptorPool(database)
    service = pool.FindServiceByName(SERVICE)
    methods = {m.name: m for m in service.methods}
    for name in ("CreateSession", "GetSession", "ListSessions", "ResetSession", "DeleteSession", "Step", "StepStream", "StepBatch", "StepBatchStream"):
        assert name in methods, name
    assert methods["Step"].input_type.full_name == "skyhold.v1.StepRequest"
    assert methods["StepStream"].output_type.full_name == "skyhold.v1.StepStreamResponse"


def test_reflection_v1_lists_the_service(channel):
    # v1 and v1alpha share their messages on the wire; only the path differs.
    call = channel.stream_stream(
        "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
        request_serializer=reflection_pb2.ServerReflectionRequest.SerializeToString,
        response_deserializer=reflection_pb2.ServerReflectionResponse.FromString,
    )
    responses = list(call(iter([reflection_pb2.ServerReflectionRequest(list_services="")]), timeout=5))
    names = [s.name for s in responses[0].list_services_response.service]
    assert SERVICE in names, names
