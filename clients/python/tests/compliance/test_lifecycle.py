"""Create, get, list (paged), step, reset and delete, as the contract says."""

import re

import pytest

from skyhold import NotFound
from compliance_support import comparable, scripted_inputs, unique_id
from skyhold.v1 import control_service_pb2 as pb

SESSION_ID = re.compile(r"^[A-Za-z0-9._~-]{1,128}$")


def test_whole_lifecycle(client, sessions):
    session_id = unique_id("life")
    session = sessions("composite", session_id=session_id)
    assert session.session_id == session_id
    assert session.kind == "composite" and session.info.preset == "default"
    assert session.info.step_count == 0 and session.info.last_sequence == 0

    fetched = client.session_info(session_id)
    assert fetched.raw == session.info.raw

    steps = scripted_inputs(5)
    first = [session.step(**step) for step in steps]
    assert [r.step_index for r in first] == [1, 2, 3, 4, 5]
    assert [r.sequence for r in first] == [1, 2, 3, 4, 5]
    assert all(r.session_id == session_id for r in first)
    info = session.get()
    assert info.step_count == 5 and info.last_sequence == 5

    reset = session.reset()
    assert reset.step_count == 0
    assert reset.raw.config == session.info.raw.config
    again = [session.step(**step) for step in steps]
    assert [r.step_index for r in again] == [1, 2, 3, 4, 5]
    assert all(r.sequence > 5 for r in again)
    # Reset means the initial state: the same inputs give the same bits.
    for before, after in zip(first, again):
        assert comparable(before.raw, keep_sequence=False) == comparable(after.raw, keep_sequence=False)

    session.delete()
    with pytest.raises(NotFound):
        client.session_info(session_id)


def test_server_chooses_an_id_when_none_is_given(client):
    with client.create_session("cascade", session_id=None) as session:
        assert SESSION_ID.match(session.session_id), session.session_id
        assert client.session_info(session.session_id).kind == "cascade"
    with pytest.raises(NotFound):
        client.session_info(session.session_id)


@pytest.mark.parametrize("kind", ["composite", "backstepping", "cascade"])
def test_every_kind_steps(sessions, kind):
    session = sessions(kind)
    for step in scripted_inputs(20):
        result = session.step(**step)
    assert result.step_index == 20
    assert result.command.shape == (3,) and result.effectiveness.shape == (3, 3)


def test_list_pages_through_every_session_in_id_order(client, sessions):
    mine = sorted(sessions("backstepping", session_id=unique_id(f"list{i}")).session_id for i in range(7))
    seen, pages, token, total = [], 0, "", None
    while True:
        response = client.stub.ListSessions(
            pb.ListSessionsRequest(page_size=3, page_token=token),
            timeout=client.timeout,
            metadata=client.metadata,
        )
        assert len(response.sessions) <= 3
        seen.extend(info.session_id for info in response.sessions)
        total = response.total_sessions
        pages += 1
        token = response.next_page_token
        if not token:
            break
    assert seen == sorted(seen), "sessions must come in id order"
    assert len(seen) == len(set(seen)), "no session may appear on two pages"
    assert set(mine) <= set(seen)
    assert total >= len(mine) and pages >= 3
    assert [info.session_id for info in client.list_sessions(page_size=2) if info.session_id in mine] == mine


def test_default_page_size_is_used_for_zero(client, sessions):
    sessions("cascade")
    response = client.stub.ListSessions(
        pb.ListSessionsRequest(page_size=0),
        timeout=client.timeout,
        metadata=client.metadata,
    )
    assert 1 <= len(response.sessions) <= 100


def test_after_a_reset_the_reported_last_sequence_is_the_one_enforced(client, sessions):
    session = sessions("composite")
    steps = scripted_inputs(4)
    for step in steps[:3]:
        session.step(**step)
    reported = session.reset().last_sequence
    assert client.session_info(session.session_id).last_sequence == reported
    attached = client.get_session(session.session_id)  # trusts the server's number
    assert attached.next_sequence == reported + 1
    assert attached.step(**steps[3]).step_index == 1
