"""The routing key every call carries (`x-skyhold-route`) and the replica
that answered (`x-skyhold-replica`), against the in-process fake."""

import asyncio

import pytest

import skyhold
from skyhold import Client
from skyhold.aio import AsyncClient
from skyhold.routing import ROUTE_HEADER

STILL = dict(dt=0.01, attitude=(0, 0, 0), reference=(0, 0, 0))


def routes(fake):
    """The route of every call the fake has seen, in order (None: no route)."""
    return [dict(seen).get(ROUTE_HEADER) for seen in fake.service.metadata_seen]


def test_calls_on_a_session_are_routed_by_its_id_from_the_create_on(fake):
    with Client(fake.address) as client:
        session = client.create_session("composite", session_id="drone-7")
        session.step(**STILL)
        session.get()
        with session.stream() as stream:
            stream.step(**STILL)
            assert stream.replica == "fake-replica"
    assert routes(fake) == ["drone-7", "drone-7", "drone-7", "drone-7"]


def test_a_create_whose_id_the_server_picks_carries_no_route(fake):
    with Client(fake.address) as client:
        client.create_session("composite")
    assert routes(fake) == [None]


def test_a_batch_is_routed_by_the_route_given_else_by_its_first_session(fake):
    fake.service.add("a")
    fake.service.add("b")
    with Client(fake.address) as client:
        a, b = client.get_session("a"), client.get_session("b")
        fake.service.metadata_seen.clear()
        client.step_batch([b.request(**STILL), a.request(**STILL)])
        client.step_batch([a.request(**STILL), b.request(**STILL)], route="formation-3")
        with client.batch_stream() as stream:
            stream.step_batch([b.request(**STILL)])
            # A stream keeps its route: a reopened one goes back where it was.
            stream.step_batch([a.request(**STILL)])
            assert stream.replica == "fake-replica"
        with client.stream(route="formation-3") as stream:
            stream.send(a.request(**STILL))
    assert routes(fake) == ["b", "formation-3", "b", "formation-3"]


def test_a_route_no_header_can_carry_is_refused_before_any_call(fake):
    with Client(fake.address) as client:
        for bad in ["", "über", "two\nlines"]:
            with pytest.raises(ValueError, match="route must be"):
                client.step_batch([], route=bad)
            with pytest.raises(ValueError, match="route must be"):
                client.stream(route=bad)
    assert fake.service.metadata_seen == []


def test_the_replica_that_answered_or_refused_is_named(fake):
    fake.service.replica = "replica-2"
    with Client(fake.address) as client:
        assert client.last_replica is None
        client.create_session("composite", session_id="drone-1")
        assert client.last_replica == "replica-2"
        with pytest.raises(skyhold.NotFound) as refused:
            client.session_info("nobody")
    assert refused.value.replica == "replica-2"


def test_the_asyncio_client_routes_and_names_the_replica_alike(fake):
    async def main():
        async with AsyncClient(fake.address) as client:
            session = await client.create_session("composite", session_id="drone-9")
            replica = client.last_replica
            await session.step(**STILL)
            async with session.stream() as stream:
                await stream.step(**STILL)
                streamed = stream.replica
            await client.step_batch([session.request(**STILL)], route="formation-1")
            return replica, streamed

    assert asyncio.run(main()) == ("fake-replica", "fake-replica")
    assert routes(fake) == ["drone-9", "drone-9", "drone-9", "formation-1"]
