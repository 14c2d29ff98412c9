import shutil
import subprocess

import grpc
import pytest

import skyhold
from skyhold import Client, channel
from fake_service import FakeService
from concurrent import futures
from skyhold.v1 import control_service_pb2_grpc as pb_grpc


def test_token_becomes_bearer_metadata():
    assert channel.metadata(None) == ()
    assert channel.metadata("abc") == (("authorization", "Bearer abc"),)
    for bad in ("", "two\nlines"):
        with pytest.raises(ValueError):
            channel.metadata(bad)


def test_tls_forms():
    assert channel.credentials(None) is None and channel.credentials(False) is None
    assert isinstance(channel.credentials(True), grpc.ChannelCredentials)
    creds = grpc.ssl_channel_credentials()
    assert channel.credentials(creds) is creds
    with pytest.raises(TypeError):
        channel.credentials(42)


def test_options_extend_the_defaults():
    merged = dict(channel.options([("grpc.max_receive_message_length", 1), ("grpc.primary_user_agent", "x")]))
    assert merged["grpc.max_receive_message_length"] == 1 and merged["grpc.primary_user_agent"] == "x"
    assert merged["grpc.max_send_message_length"] == 64 * 1024 * 1024


def test_timeouts_must_be_positive():
    with pytest.raises(ValueError):
        Client("127.0.0.1:1", timeout=0)


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command to make a certificate")
def test_tls_with_a_pem_bundle_path(tmp_path):
    key, cert = tmp_path / "key.pem", tmp_path / "cert.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=localhost",
         "-addext", "subjectAltName=IP:127.0.0.1,DNS:localhost", "-keyout", str(key), "-out", str(cert)],
        check=True,
        capture_output=True,
    )
    service = FakeService()
    service.add("a")
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    pb_grpc.add_ControlServiceServicer_to_server(service, server)
    port = server.add_secure_port("127.0.0.1:0", grpc.ssl_server_credentials([(key.read_bytes(), cert.read_bytes())]))
    server.start()
    try:
        with Client(f"127.0.0.1:{port}", tls=cert, token="t") as client:
            assert client.get_session("a").step(0.01, (0, 0, 0), (0, 0, 0)).step_index == 1
        with Client(f"127.0.0.1:{port}", timeout=1.0, retry=skyhold.NO_RETRY) as plain:
            with pytest.raises(skyhold.SkyholdError):
                plain.session_info("a")
    finally:
        server.stop(None)
