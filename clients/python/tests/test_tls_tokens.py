"""TLS and bearer tokens from the Python client against the real server:
certificates made in the test (trustme), `tls=` and `token=` doing what
they say, and the refusals a stranger meets: another CA, an expired
certificate, no or a wrong token, another token's session, a client
certificate the server does not know."""

from __future__ import annotations

import datetime
import subprocess
from collections.abc import Iterator
from pathlib import Path

import grpc
import pytest
import trustme

import skyhold
from skyhold import Client, LocalServer
from skyhold.server import LISTENING, find_binary

ALICE = "alice-token-0123456789"
BOB = "bob-token-0123456789ab"
OPS = "ops-token-0123456789abc"
NO_RETRY = dict(timeout=5.0, retry=skyhold.NO_RETRY)


def server_files(tmp: Path, ca: trustme.CA, *, expired: bool = False) -> list[str]:
    """The --tls-cert/--tls-key arguments of a certificate for 127.0.0.1."""
    if expired:
        now = datetime.datetime.now(datetime.timezone.utc)
        day = datetime.timedelta(days=1)
        leaf = ca.issue_cert("127.0.0.1", "localhost", not_before=now - 30 * day, not_after=now - day)
    else:
        leaf = ca.issue_cert("127.0.0.1", "localhost")
    cert, key = tmp / "server.pem", tmp / "server.key"
    leaf.cert_chain_pems[0].write_to_path(str(cert))
    leaf.private_key_pem.write_to_path(str(key))
    return ["--tls-cert", str(cert), "--tls-key", str(key)]


def ca_file(tmp: Path, ca: trustme.CA, name: str) -> Path:
    path = tmp / f"{name}.pem"
    ca.cert_pem.write_to_path(str(path))
    return path


@pytest.fixture
def tls_server(tmp_path: Path) -> Iterator[tuple[LocalServer, Path, Path]]:
    """A server with TLS and tokens; the path of its CA, and of its token file."""
    ca = trustme.CA()
    tokens = tmp_path / "tokens"
    tokens.write_text(f"alice:{ALICE}\nbob:{BOB}\nops:{OPS}:admin\n")
    ca_path = ca_file(tmp_path, ca, "ca")
    args = [*server_files(tmp_path, ca), "--tokens", str(tokens)]
    with LocalServer(args=args, tls=ca_path) as server:
        yield server, ca_path, tokens


def test_tls_and_a_token_fly_a_session(tls_server: tuple[LocalServer, Path, Path]) -> None:
    server, ca, _ = tls_server
    assert server.address is not None
    with Client(server.address, tls=ca, token=ALICE, **NO_RETRY) as client:
        with client.create_session("composite", session_id="py-tls") as session:
            assert session.step(0.01, (0.1, 0.0, 0.0), (0.2, 0.0, 0.0)).step_index == 1
            info = session.get()
            assert info.owner == "alice" and info.state == "ready" and not info.failed
            with session.stream() as stream:
                assert stream.step(0.01, (0.1, 0.0, 0.0), (0.2, 0.0, 0.0)).step_index == 2


def test_no_token_or_a_wrong_one_is_unauthenticated(tls_server: tuple[LocalServer, Path, Path]) -> None:
    server, ca, _ = tls_server
    assert server.address is not None
    for token in (None, "not-a-token-of-this-server"):
        with Client(server.address, tls=ca, token=token, **NO_RETRY) as client:
            with pytest.raises(skyhold.Unauthenticated):
                client.create_session("cascade")
            with pytest.raises(skyhold.Unauthenticated):
                list(client.list_sessions())


def test_another_tokens_session_is_permission_denied_and_an_admin_sees_all(
    tls_server: tuple[LocalServer, Path, Path],
) -> None:
    server, ca, _ = tls_server
    assert server.address is not None
    with (
        Client(server.address, tls=ca, token=ALICE, **NO_RETRY) as alice,
        Client(server.address, tls=ca, token=BOB, **NO_RETRY) as bob,
        Client(server.address, tls=ca, token=OPS, **NO_RETRY) as ops,
    ):
        alice.create_session("cascade", session_id="alices")
        bob.create_session("cascade", session_id="bobs")
        step = alice.get_session("alices").request(0.01, (0.0, 0.0, 0.0), (0.1, 0.0, 0.0))
        with pytest.raises(skyhold.PermissionDenied):
            bob.send_step(step)
        for call in (bob.session_info, bob.reset_session, bob.delete_session):
            with pytest.raises(skyhold.PermissionDenied):
                call("alices")
        assert [s.session_id for s in bob.list_sessions()] == ["bobs"]
        assert sorted(s.session_id for s in ops.list_sessions()) == ["alices", "bobs"]
        ops.delete_session("alices")
        assert [s.session_id for s in alice.list_sessions()] == []


def test_a_client_trusting_another_ca_or_meeting_an_expired_certificate_is_refused(tmp_path: Path) -> None:
    ca, stranger = trustme.CA(), trustme.CA()
    with LocalServer(args=server_files(tmp_path, ca), tls=ca_file(tmp_path, ca, "ca")) as server:
        assert server.address is not None
        with Client(server.address, tls=ca_file(tmp_path, stranger, "stranger"), **NO_RETRY) as client:
            with pytest.raises(skyhold.Unavailable):
                client.create_session("cascade")
        with Client(server.address, **NO_RETRY) as plaintext:
            with pytest.raises(skyhold.SkyholdError):
                plaintext.create_session("cascade")
    # A server with an expired certificate starts (it does not judge its
    # own), and every client refuses it.
    expired_dir = tmp_path / "expired"
    expired_dir.mkdir()
    command = [
        str(find_binary()),
        "serve",
        "--addr",
        "127.0.0.1:0",
        "--state-dir",
        "",
        *server_files(expired_dir, ca, expired=True),
    ]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert process.stdout is not None
        match = LISTENING.match(process.stdout.readline())
        assert match, "the server did not start"
        with Client(f"127.0.0.1:{match['port']}", tls=ca_file(tmp_path, ca, "ca"), **NO_RETRY) as client:
            with pytest.raises(skyhold.Unavailable):
                client.create_session("cascade")
    finally:
        process.terminate()
        process.wait(10)


def test_with_a_client_ca_only_a_known_client_certificate_connects(tmp_path: Path) -> None:
    ca, clients, stranger = trustme.CA(), trustme.CA(), trustme.CA()
    ca_path = ca_file(tmp_path, ca, "ca")
    args = [*server_files(tmp_path, ca), "--tls-client-ca", str(ca_file(tmp_path, clients, "clients"))]

    def credentials(issuer: trustme.CA | None) -> grpc.ChannelCredentials:
        if issuer is None:
            return grpc.ssl_channel_credentials(root_certificates=ca_path.read_bytes())
        leaf = issuer.issue_cert("client.test")
        return grpc.ssl_channel_credentials(
            root_certificates=ca_path.read_bytes(),
            private_key=leaf.private_key_pem.bytes(),
            certificate_chain=leaf.cert_chain_pems[0].bytes(),
        )

    with LocalServer(args=args, tls=credentials(clients)) as server:
        assert server.address is not None
        with Client(server.address, tls=credentials(clients), **NO_RETRY) as client:
            client.create_session("cascade")
        for issuer in (None, stranger):
            with Client(server.address, tls=credentials(issuer), **NO_RETRY) as client:
                with pytest.raises(skyhold.SkyholdError):
                    client.create_session("cascade")
