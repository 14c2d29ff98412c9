"""Nothing lost across a crash, from the Python client: a real server on a
state directory is killed with SIGKILL while its commits lag (a long
`--commit-interval`), started again on the same directory and port, and the
same `Session` objects carry on; their answers are bit-identical to twins on
a server that never stopped, because the client re-sent what the server had
not committed."""

from __future__ import annotations

from pathlib import Path

from flight_inputs import flight, free_port

import skyhold
from skyhold import Client, LocalServer

PATIENT = skyhold.RetryPolicy(max_attempts=30, initial_backoff=0.05, max_backoff=0.5)


def test_sessions_resume_bit_identical_after_sigkill_with_the_client_replaying(tmp_path: Path) -> None:
    port = free_port()
    # Commits lag by seconds and checkpoints come every 25 steps: the kill
    # loses steps the server had answered, which only the replay restores.
    args = ["--commit-interval", "3s", "--checkpoint-every", "25"]
    durable = LocalServer(args=args, state_dir=tmp_path / "state", port=port)
    with durable, LocalServer() as twin_server:
        assert durable.address is not None and twin_server.address is not None
        with Client(durable.address, retry=PATIENT) as client, Client(twin_server.address) as twins:
            kinds = ["composite", "backstepping", "cascade"]
            sessions = [client.create_session(kind, session_id=f"replay-{kind}") for kind in kinds]
            twin_sessions = [twins.create_session(kind, session_id=f"replay-{kind}") for kind in kinds]
            streams = [s.stream() for s in sessions[:2]]
            for k in range(1, 61):
                # Two sessions over streams, one by unary calls.
                got = [streams[0].step(**flight(k)), streams[1].step(**flight(k)), sessions[2].step(**flight(k))]
                want = [t.step(**flight(k)) for t in twin_sessions]
                assert got == want
            kept = [s.unsettled for s in sessions]
            assert all(n > 0 for n in kept), f"nothing left uncommitted: {kept}"
            durable.kill()
            durable.start()
            for k in range(61, 121):
                got = [streams[0].step(**flight(k)), streams[1].step(**flight(k)), sessions[2].step(**flight(k))]
                want = [t.step(**flight(k)) for t in twin_sessions]
                assert got == want, f"step {k}"
            for stream in streams:
                stream.close()
            assert [client.session_info(s.session_id).last_sequence for s in sessions] == [120] * 3
