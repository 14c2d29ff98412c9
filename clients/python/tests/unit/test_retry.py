import asyncio

import grpc
import pytest

import skyhold
from skyhold import Client, RetryPolicy
from skyhold.aio import AsyncClient
from skyhold.retry import call_with_retry
from fake_service import Fault

FAST = RetryPolicy(max_attempts=4, initial_backoff=0.001, max_backoff=0.004, jitter=0.0)


def test_backoff_grows_and_is_capped():
    policy = RetryPolicy(max_attempts=5, initial_backoff=0.1, max_backoff=0.3, multiplier=2.0, jitter=0.0)
    assert list(policy.backoffs()) == [0.1, 0.2, 0.3, 0.3]


def test_jitter_only_shortens_waits():
    policy = RetryPolicy(max_attempts=50, initial_backoff=0.1, max_backoff=0.1, jitter=0.5)
    assert all(0.05 <= wait <= 0.1 for wait in policy.backoffs())


def test_attempts_are_bounded_and_the_last_error_raised():
    calls, waits = [], []

    def attempt():
        calls.append(1)
        raise skyhold.Unavailable(f"down {len(calls)}")

    with pytest.raises(skyhold.Unavailable, match="down 4"):
        call_with_retry(FAST, attempt, sleep=waits.append)
    assert len(calls) == 4 and waits == [0.001, 0.002, 0.004]


def test_a_delay_the_server_asked_for_is_waited_up_to_max_pushback():
    errors = [skyhold.Unavailable("held"), skyhold.Unavailable("held"), None]
    errors[0].retry_delay, errors[1].retry_delay = 1.5, 60.0
    waits = []

    def attempt():
        error = errors.pop(0)
        if error is not None:
            raise error
        return "ok"

    policy = RetryPolicy(max_attempts=4, initial_backoff=0.001, max_backoff=0.004, jitter=0.0, max_pushback=5.0)
    assert call_with_retry(policy, attempt, sleep=waits.append) == "ok"
    assert waits == [1.5, 5.0]


def test_contract_errors_are_not_retried():
    calls = []

    def attempt():
        calls.append(1)
        raise skyhold.InvalidArgument("bad dt", field_violations=[("dt", "must be positive")])

    with pytest.raises(skyhold.InvalidArgument):
        call_with_retry(FAST, attempt, sleep=lambda _: None)
    assert len(calls) == 1


@pytest.mark.parametrize("bad", [dict(max_attempts=0), dict(multiplier=0.5), dict(jitter=2.0)])
def test_policies_are_checked(bad):
    with pytest.raises(ValueError):
        RetryPolicy(**bad)


def test_a_lost_step_answer_is_retried_with_the_same_sequence(fake):
    fake.service.add("a")
    fake.service.faults = [Fault(lose_answer=True), Fault(grpc.StatusCode.DEADLINE_EXCEEDED, lose_answer=True)]
    with Client(fake.address, retry=FAST) as client:
        session = client.get_session("a")
        result = session.step(0.01, (0.1, 0, 0), (0, 0, 0))
        assert [r.sequence for r in fake.service.received] == [1, 1, 1]
        assert fake.service.sessions["a"].steps == 1
        assert result.step_index == 1 and result.sequence == 1 and result.command[0] == 1.0
        assert session.step(0.01, (0, 0, 0), (0, 0, 0)).sequence == 2


def test_a_step_that_misses_its_deadline_is_retried_without_stepping_twice(fake):
    fake.service.add("a")
    fake.service.faults = [Fault(stall=0.5)]
    with Client(fake.address, timeout=0.1, retry=RetryPolicy(max_attempts=10, initial_backoff=0.2, jitter=0.0)) as client:
        result = client.get_session("a").step(0.01, (0, 0, 0), (0, 0, 0))
    assert result.step_index == 1
    assert fake.service.sessions["a"].steps == 1
    assert {r.sequence for r in fake.service.received} == {1}


def test_retries_stop_after_max_attempts(fake):
    fake.service.add("a")
    fake.service.faults = [Fault()] * 10
    with Client(fake.address, retry=FAST) as client:
        session = client.get_session("a")
        with pytest.raises(skyhold.Unavailable):
            session.step(0.01, (0, 0, 0), (0, 0, 0))
    assert len(fake.service.faults) == 6


def test_contract_errors_from_the_server_raise_at_once(fake):
    fake.service.add("a")
    with Client(fake.address, retry=FAST) as client:
        session = client.get_session("a")
        with pytest.raises(skyhold.InvalidArgument) as caught:
            session.step(0.0, (0, 0, 0), (0, 0, 0))
    assert caught.value.field_violations == [("dt", "must be positive")]
    assert len(fake.service.received) == 1


def test_a_create_with_an_id_survives_a_lost_answer(fake):
    fake.service.faults = [Fault(lose_answer=True)]
    with Client(fake.address, retry=FAST) as client:
        session = client.create_session("composite", session_id="mine")
    assert session.session_id == "mine" and list(fake.service.sessions) == ["mine"]


def test_a_create_without_an_id_is_not_retried(fake):
    fake.service.faults = [Fault(lose_answer=True)]
    with Client(fake.address, retry=FAST) as client:
        with pytest.raises(skyhold.Unavailable):
            client.create_session("composite")
    assert len(fake.service.sessions) == 1


def test_a_retried_delete_that_already_took_succeeds(fake):
    fake.service.add("a")
    fake.service.faults = [Fault(lose_answer=True)]
    with Client(fake.address, retry=FAST) as client:
        client.delete_session("a")
        assert "a" not in fake.service.sessions
        with pytest.raises(skyhold.NotFound):
            client.delete_session("a")


def test_a_broken_stream_is_reopened_and_the_step_resent(fake):
    fake.service.add("a")
    with Client(fake.address, retry=FAST) as client:
        session = client.get_session("a")
        with session.stream() as stream:
            assert stream.step(0.01, (0, 0, 0), (0, 0, 0)).step_index == 1
            fake.service.faults = [Fault(lose_answer=True)]
            result = stream.step(0.01, (0, 0, 0), (0, 0, 0))
            assert stream.reconnects == 1
            assert stream.step(0.01, (0, 0, 0), (0, 0, 0)).step_index == 3
    assert result.step_index == 2 and result.sequence == 2
    assert [r.sequence for r in fake.service.received] == [1, 2, 2, 3]
    assert fake.service.sessions["a"].steps == 3 and fake.service.streams_opened == 2


def test_a_stalled_stream_step_times_out_and_is_resent(fake):
    fake.service.add("a")
    fake.service.faults = [Fault(stall=1.0)]
    with Client(fake.address, retry=FAST) as client:
        with client.get_session("a").stream(step_timeout=0.2) as stream:
            result = stream.step(0.01, (0, 0, 0), (0, 0, 0))
            assert stream.reconnects >= 1
    assert result.step_index == 1 and fake.service.sessions["a"].steps == 1


def test_a_stream_item_error_raises_and_the_stream_goes_on(fake):
    fake.service.add("a")
    with Client(fake.address, retry=FAST) as client:
        with client.get_session("a").stream() as stream:
            with pytest.raises(skyhold.InvalidArgument) as caught:
                stream.step(-1.0, (0, 0, 0), (0, 0, 0))
            assert caught.value.fields == ["dt"]
            assert stream.step(0.01, (0, 0, 0), (0, 0, 0)).step_index == 1
            assert stream.reconnects == 0


def test_batch_results_and_item_errors(fake):
    fake.service.add("a")
    fake.service.add("b")
    with Client(fake.address, retry=FAST) as client:
        a, b = client.get_session("a"), client.get_session("b")
        results = client.step_batch([a.request(0.01, (0, 0, 0), (0, 0, 0)), b.request(0.01, (0, 0, 0), (0, 0, 0))])
        assert [r.session_id for r in results] == ["a", "b"]
        requests = [a.request(0.01, (0, 0, 0), (0, 0, 0)), b.request(0.0, (0, 0, 0), (0, 0, 0))]
        with pytest.raises(skyhold.InvalidArgument) as caught:
            client.step_batch(requests)
        assert caught.value.index == 1
        mixed = client.step_batch([a.request(0.01, (0, 0, 0), (0, 0, 0)), b.request(0.0, (0, 0, 0), (0, 0, 0))], return_errors=True)
        assert mixed[0].step_index == 3 and isinstance(mixed[1], skyhold.InvalidArgument)


def test_the_token_is_sent_as_bearer_metadata(fake):
    fake.service.add("a")
    with Client(fake.address, token="s3cret") as client:
        client.get_session("a").step(0.01, (0, 0, 0), (0, 0, 0))
    assert ("authorization", "Bearer s3cret") in fake.service.metadata_seen[-1]


def test_list_iterates_every_page(fake):
    for i in range(7):
        fake.service.add(f"s{i}")
    with Client(fake.address) as client:
        assert [info.session_id for info in client.list_sessions(page_size=3)] == [f"s{i}" for i in range(7)]


def test_sessions_are_deleted_on_exit(fake):
    with Client(fake.address) as client:
        with client.create_session("composite", session_id="gone"):
            assert "gone" in fake.service.sessions
    assert "gone" not in fake.service.sessions


def test_server_errors_carry_field_violations(fake):
    with Client(fake.address) as client:
        with pytest.raises(skyhold.InvalidArgument) as caught:
            client.create_session("composite", config={"tracking": {"ke1": {"roll": -1.0}}})
        assert caught.value.field_violations == [("config.composite.tracking.ke1.roll", "must be positive")]
        client.create_session("composite", session_id="x")
        with pytest.raises(skyhold.AlreadyExists):
            client.create_session("composite", session_id="x")
        with pytest.raises(skyhold.NotFound):
            client.get_session("nope")


def test_async_client_retries_and_streams(fake):
    fake.service.add("a")

    async def main():
        async with AsyncClient(fake.address, retry=FAST, token="t") as client:
            async with client.get_session("a") as session:
                fake.service.faults = [Fault(lose_answer=True)]
                first = await session.step(0.01, (0, 0, 0), (0, 0, 0))
                async with session.stream() as stream:
                    second = await stream.step(0.01, (0, 0, 0), (0, 0, 0))
                    fake.service.faults = [Fault(lose_answer=True)]
                    third = await stream.step(0.01, (0, 0, 0), (0, 0, 0))
                    assert stream.reconnects == 1
                    with pytest.raises(skyhold.InvalidArgument):
                        await stream.step(0.0, (0, 0, 0), (0, 0, 0))
                batch = await client.step_batch([session.request(0.01, (0, 0, 0), (0, 0, 0))])
                return first, second, third, batch

    first, second, third, batch = asyncio.run(main())
    assert [r.step_index for r in (first, second, third, batch[0])] == [1, 2, 3, 4]
    assert [r.sequence for r in fake.service.received] == [1, 1, 2, 3, 3, 4, 5]
    assert "a" not in fake.service.sessions


def test_async_create_errors_are_typed(fake):
    async def main():
        async with AsyncClient(fake.address) as client:
            async with client.create_session("composite", session_id="x") as session:
                assert session.session_id == "x"
                with pytest.raises(skyhold.AlreadyExists):
                    await client.create_session("composite", session_id="x")
                names = [info.session_id async for info in client.list_sessions()]
                assert names == ["x"]

    asyncio.run(main())
    assert fake.service.sessions == {}
