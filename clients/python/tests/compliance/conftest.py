"""Fixtures of the compliance suite: a client for the server under test
(`--address`, or the project's own server started for the run), sessions
that are deleted afterwards, and reproducible step inputs.

Every session id starts with a random prefix, so the suite can run against a
server that others use at the same time.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable, Iterator

import pytest

from skyhold import Client, NotFound, Session, SkyholdError

sys.path.insert(0, str(Path(__file__).parent))

from compliance_support import unique_id  # noqa: E402


@pytest.fixture
def sessions(client: Client) -> Iterator[Callable[..., Session]]:
    """`sessions(kind="composite", **create_kwargs)` creates a session that is
    deleted when the test ends."""
    created: list[Session] = []

    def create(kind: str = "composite", **kwargs) -> Session:
        kwargs.setdefault("session_id", unique_id(kind))
        session = client.create_session(kind, **kwargs)
        created.append(session)
        return session

    yield create
    for session in created:
        try:
            session.delete()
        except NotFound:
            pass
        except SkyholdError as error:  # pragma: no cover - reported, not fatal
            print(f"could not delete {session.session_id}: {error}")
