"""The asyncio client against the same server: lifecycle, stream, batch and
errors, with the same bits as the synchronous client."""

import asyncio

import pytest

import skyhold
from compliance_support import comparable, scripted_inputs, unique_id
from skyhold import AsyncClient


def test_async_client_gives_the_same_bits_as_sync(client, server_address, server_token):
    steps = scripted_inputs(50, seed=21)
    with client.create_session("composite", session_id=unique_id("sync")) as session:
        expected = [comparable(session.step(**s).raw) for s in steps]

    async def run():
        async with AsyncClient(server_address, token=server_token) as aclient:
            async with aclient.create_session("composite", session_id=unique_id("async")) as unary:
                by_unary = [comparable((await unary.step(**s)).raw) for s in steps]
            async with aclient.create_session("composite", session_id=unique_id("astream")) as streamed:
                async with streamed.stream() as stream:
                    by_stream = [comparable((await stream.step(**s)).raw) for s in steps]
                assert (await streamed.get()).step_count == len(steps)
            async with aclient.create_session("composite", session_id=unique_id("abatch")) as batched:
                async with aclient.batch_stream() as stream:
                    by_batch = [comparable((await stream.step_batch([batched.request(**s)]))[0].raw) for s in steps]
            return by_unary, by_stream, by_batch, unary.session_id

    by_unary, by_stream, by_batch, deleted = asyncio.run(run())
    assert by_unary == expected and by_stream == expected and by_batch == expected
    with pytest.raises(skyhold.NotFound):
        client.session_info(deleted)


def test_async_errors_are_typed(server_address, server_token):
    async def run():
        async with AsyncClient(server_address, token=server_token) as aclient:
            with pytest.raises(skyhold.NotFound):
                await aclient.session_info(unique_id("missing"))
            with pytest.raises(skyhold.InvalidArgument) as caught:
                await aclient.create_session("composite", config={"tracking": {"ke1": {"roll": -1.0}}})
            assert "config.composite.tracking.ke1.roll" in caught.value.fields
            async with aclient.create_session("cascade") as session:
                async with session.stream() as stream:
                    with pytest.raises(skyhold.InvalidArgument) as caught:
                        await stream.step(**dict(scripted_inputs(1)[0], dt=0.0))
                    assert "dt" in caught.value.fields
                    assert (await stream.step(**scripted_inputs(1)[0])).step_index == 1

    asyncio.run(run())
