"""Shared pytest options and fixtures for every test under clients/python/tests.

`--address HOST:PORT` points the tests that need a server at a running one;
without it, the first test that asks for `server_address` starts the
project's own server on a free loopback port (see `skyhold.LocalServer`) and
it is stopped when the run ends.
"""

from __future__ import annotations

import os
from typing import Iterator, Optional

import pytest

from skyhold import Client, LocalServer


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("skyhold")
    group.addoption(
        "--address",
        default=os.environ.get("SKYHOLD_ADDRESS"),
        help="HOST:PORT of a running skyhold server to test (default: $SKYHOLD_ADDRESS, "
        "else start the project's server on a free loopback port)",
    )
    group.addoption("--token", default=os.environ.get("SKYHOLD_TOKEN"), help="bearer token sent on every call")
    group.addoption(
        "--server-arg",
        action="append",
        default=[],
        help="extra argument for the locally started `skyhold serve` (repeatable)",
    )


@pytest.fixture(scope="session")
def server_address(request: pytest.FixtureRequest) -> Iterator[str]:
    """HOST:PORT of the server under test."""
    address: Optional[str] = request.config.getoption("--address")
    if address:
        yield address
        return
    with LocalServer(args=request.config.getoption("--server-arg")) as server:
        assert server.address is not None
        yield server.address


@pytest.fixture(scope="session")
def server_token(request: pytest.FixtureRequest) -> Optional[str]:
    return request.config.getoption("--token")


@pytest.fixture(scope="session")
def client(server_address: str, server_token: Optional[str]) -> Iterator[Client]:
    """A `skyhold.Client` connected to the server under test."""
    with Client(server_address, token=server_token, timeout=10.0) as connected:
        yield connected
