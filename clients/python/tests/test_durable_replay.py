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


def test_a_formation_reopens_after_a_restart_and_a_crash_behind_it_refuses_its_rows(tmp_path: Path) -> None:
    import numpy as np

    from skyhold.replay import is_behind

    port = free_port()
    args = ["--commit-interval", "3s", "--checkpoint-every", "25"]
    durable = LocalServer(args=args, state_dir=tmp_path / "state", port=port)
    kinds = ["composite", "backstepping", "cascade", "indi"]
    ids = [f"wing-{kind}" for kind in kinds]

    def columns(k: int) -> dict[str, object]:
        f = flight(k)
        return {
            "dt": f["dt"],
            "attitude": np.tile(f["attitude"], (len(ids), 1)),
            "reference": np.tile(f["reference"], (len(ids), 1)),
            "gyro": np.tile(f["gyro"], (len(ids), 1)),
            "airspeed": f["airspeed"],
        }

    with durable, LocalServer() as twin_server:
        assert durable.address is not None and twin_server.address is not None
        with Client(durable.address, retry=PATIENT) as client, Client(twin_server.address) as twins:
            for kind, session_id in zip(kinds, ids):
                client.create_session(kind, session_id=session_id)
            twin_sessions = [twins.create_session(kind, session_id=i) for kind, i in zip(kinds, ids)]

            def step_and_compare(formation: skyhold.Formation, k: int) -> None:
                answer = formation.step(**columns(k))
                assert answer.errors == {}, f"step {k}"
                want = np.array([t.step(**flight(k)).command for t in twin_sessions])
                assert answer.command.tobytes() == want.tobytes(), f"step {k}"

            with client.formation(ids) as formation:
                for k in range(1, 21):
                    step_and_compare(formation, k)
                # A graceful stop commits everything: the formation reopens
                # on the restarted server and flies on, bit for bit.
                durable.terminate()
                durable.start()
                for k in range(21, 41):
                    step_and_compare(formation, k)
                assert formation.reconnects >= 1
                # A crash with the commits lagging loses steps 21 to 40: the
                # rows are refused as behind, not stepped from older states.
                durable.kill()
                durable.start()
                answer = formation.step(**columns(41))
                assert sorted(answer.errors) == [0, 1, 2, 3]
                assert all(is_behind(e) for e in answer.errors.values()), answer.errors
                assert not answer.ok.any()
            assert [client.session_info(i).last_sequence for i in ids] == [20] * 4
