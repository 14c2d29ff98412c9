"""The README's grpcurl calls, sent as grpcurl would send them: each
command's `-d` JSON is read into the method's request type with protobuf's
JSON mapping (which grpcurl uses too) and the call is made on the method's
path. grpcurl itself is not packaged where CI runs; the `list` it shows is
checked against reflection by tests/service/discovery.rs."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import grpc
from google.protobuf import descriptor_pool, json_format, message_factory
from grpc_health.v1 import health_pb2  # noqa: F401  (registers grpc.health.v1)

import skyhold.v1.control_service_pb2  # noqa: F401  (registers skyhold.v1)
from compliance_support import unique_id

README = Path(__file__).resolve().parents[4] / "README.md"


def readme_grpcurl_calls() -> list[tuple[str, str]]:
    """(method, JSON body) of every grpcurl call in the README's sh blocks,
    in order; `list` and other commands without a method are left out."""
    text = README.read_text()
    blocks = re.findall(r"```sh\n(.*?)```", text, flags=re.S)
    calls = []
    for block in blocks:
        joined = block.replace("\\\n", " ")
        # A quoted -d body may span lines: split the whole block, then cut it at each grpcurl.
        words = shlex.split(joined, comments=True)
        starts = [i for i, w in enumerate(words) if w == "grpcurl"]
        for start, end in zip(starts, starts[1:] + [len(words)]):
            command = words[start:end]
            body = command[command.index("-d") + 1] if "-d" in command else "{}"
            methods = [w for w in command if re.fullmatch(r"[\w.]+\.\w+/\w+", w)]
            if methods:
                calls.append((methods[0], body))
    return calls


def test_the_readme_shows_the_calls():
    methods = [m for m, _ in readme_grpcurl_calls()]
    assert methods == [
        "grpc.health.v1.Health/Check",
        "skyhold.v1.ControlService/CreateSession",
        "skyhold.v1.ControlService/Step",
        "skyhold.v1.ControlService/DeleteSession",
    ]


def test_the_readme_grpcurl_calls_succeed(server_address, server_token):
    pool = descriptor_pool.Default()
    # The README's fixed session id, made unique so the suite can share a server.
    session_id = unique_id("readme")
    metadata = [("authorization", f"Bearer {server_token}")] if server_token else None
    with grpc.insecure_channel(server_address) as channel:
        for method, body in readme_grpcurl_calls():
            service_name, method_name = method.rsplit("/", 1)
            descriptor = pool.FindServiceByName(service_name).FindMethodByName(method_name)
            request_type = message_factory.GetMessageClass(descriptor.input_type)
            response_type = message_factory.GetMessageClass(descriptor.output_type)
            request = json_format.Parse(body.replace("drone-1", session_id), request_type())
            call = channel.unary_unary(
                f"/{method}",
                request_serializer=request_type.SerializeToString,
                response_deserializer=response_type.FromString,
            )
            response = call(request, timeout=10, metadata=metadata)
            if method_name == "Step":
                assert response.sequence == 1 and response.HasField("command"), response
            if method_name == "Check":
                assert response.status == health_pb2.HealthCheckResponse.SERVING
