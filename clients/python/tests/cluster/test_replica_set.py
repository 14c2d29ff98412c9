"""Three replicas behind nginx (deploy/nginx/skyhold.conf), from the Python
client: 300 sessions created and streamed through nginx, each routed by its
id to one replica for its whole life and the sessions spread over all
three; a replica killed with SIGKILL mid-stream and one drained with
SIGTERM, each started again on its state directory, their sessions going on
bit for bit beside twins on a server that never stopped.

Without the shared state store a session lives on its replica: the failover
measured here is that replica coming back. The pauses are printed, not
asserted. `make test-cluster` runs this; it needs nginx (.ci/run installs it).
"""

from __future__ import annotations

import statistics
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import grpc
import pytest
from cluster_support import Nginx, replica
from flight_inputs import flight, free_port
from grpc_health.v1 import health_pb2, health_pb2_grpc

from skyhold import NO_RETRY, Client, LocalServer, RetryPolicy, Session, SessionStream, Unavailable

SESSIONS = 300
NAMES = ["replica-0", "replica-1", "replica-2"]
KINDS = ["composite", "backstepping", "cascade"]
# Clients ride out a replica's restart (about a second) by retrying.
PATIENT = RetryPolicy(max_attempts=80, initial_backoff=0.05, max_backoff=0.25)


@dataclass
class Fleet:
    replicas: dict[str, LocalServer]
    nginx: Nginx
    client: Client
    twin_client: Client
    sessions: list[Session] = field(default_factory=list)
    twins: list[Session] = field(default_factory=list)
    streams: list[SessionStream] = field(default_factory=list)
    home: dict[str, str] = field(default_factory=dict)
    k: int = 0
    killed: str | None = None

    def on(self, name: str) -> list[int]:
        """The indices of the sessions that live on replica `name`."""
        return [i for i, s in enumerate(self.sessions) if self.home[s.session_id] == name]

    def round(self, event_at: int | None = None, event: Callable[[], None] | None = None) -> dict[int, float]:
        """Steps every session once over its stream, `event` first run just
        before session `event_at`; checks each answer against its twin's and
        the replica against the session's home. Returns how long each
        session's step took."""
        self.k += 1
        # Each session its own inputs: 0.37 s of flight apart.
        inputs = [flight(self.k + 37 * i) for i in range(SESSIONS)]
        wanted = self.twin_client.step_batch(
            [t.request(**inputs[i]) for i, t in enumerate(self.twins)]  # type: ignore[arg-type]
        )
        took: dict[int, float] = {}
        for i, (session, stream) in enumerate(zip(self.sessions, self.streams, strict=True)):
            if i == event_at and event is not None:
                event()
            started = time.monotonic()
            got = stream.step(**inputs[i])  # type: ignore[arg-type]
            took[i] = time.monotonic() - started
            assert got == wanted[i], f"{session.session_id} step {self.k}"
            assert stream.replica == self.home[session.session_id], f"{session.session_id} moved"
        return took


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    root = tmp_path_factory.mktemp("cluster")
    ports = [free_port() for _ in NAMES]
    replicas = {name: replica(root, name, port) for name, port in zip(NAMES, ports, strict=True)}
    nginx = Nginx(root / "nginx", ports, free_port())
    twin_server = LocalServer()
    try:
        for server in replicas.values():
            server.start()
        nginx.start()
        twin_server.start()
        assert twin_server.address is not None
        with Client(nginx.address, retry=PATIENT) as client, Client(twin_server.address) as twin_client:
            fleet = Fleet(replicas, nginx, client, twin_client)
            # The client picks the ids, so that a create is routed like every
            # later call. Creates wait for their commit (up to the 2 s commit
            # interval): made at once, they share it.
            ids = [f"drone-{i:03d}" for i in range(SESSIONS)]
            def create(i: int) -> Session:
                return client.create_session(KINDS[i % len(KINDS)], session_id=ids[i])

            with ThreadPoolExecutor(max_workers=100) as pool:
                fleet.sessions = list(pool.map(create, range(SESSIONS)))
            for i, sid in enumerate(ids):
                fleet.twins.append(twin_client.create_session(KINDS[i % len(KINDS)], session_id=sid))
                assert client.session_info(sid).session_id == sid
                assert client.last_replica in NAMES
                fleet.home[sid] = client.last_replica
            fleet.streams = [s.stream() for s in fleet.sessions]
            yield fleet
            for stream in fleet.streams:
                stream.close()
    finally:
        nginx.stop()
        for server in [*replicas.values(), twin_server]:
            server.stop()


def report(what: str, outage: float, rounds: list[dict[int, float]], hit: list[int]) -> None:
    """Prints each hit session's pause: its longest step from the event on."""
    stalls = [max(took[i] for took in rounds) for i in hit]
    print(
        f"\n{what}: replica back after {outage:.3f} s; the pause of its {len(stalls)} sessions: "
        f"p50 {statistics.median(stalls):.3f} s, max {max(stalls):.3f} s"
    )


def test_each_session_stays_on_one_replica_and_the_sessions_spread_over_all_three(fleet: Fleet) -> None:
    for _ in range(10):
        fleet.round()
    spread = Counter(fleet.home.values())
    print(f"\nsessions per replica: {dict(sorted(spread.items()))}")
    assert set(spread) == set(NAMES), spread
    assert all(stream.reconnects == 0 for stream in fleet.streams)


def test_a_replica_killed_mid_stream_comes_back_and_its_sessions_replay_and_continue_bit_for_bit(
    fleet: Fleet,
) -> None:
    for _ in range(5):
        fleet.round()
    at = SESSIONS // 2
    victim_name = fleet.home[fleet.sessions[at].session_id]
    victim, hit = fleet.replicas[victim_name], fleet.on(victim_name)
    fleet.killed = victim_name
    # Commits lag by 2 s: the kill loses answers that only the replay brings back.
    assert any(fleet.sessions[i].unsettled > 0 for i in hit)
    timing: dict[str, float] = {}

    def restart() -> None:
        time.sleep(1.0)
        victim.start()
        timing["back"] = time.monotonic()

    restarter = threading.Thread(target=restart)

    def kill() -> None:
        victim.kill()
        timing["killed"] = time.monotonic()
        restarter.start()
        # During the outage its sessions get a clear UNAVAILABLE from nginx.
        with Client(fleet.nginx.address, retry=NO_RETRY) as impatient:
            with pytest.raises(Unavailable, match="unreachable") as refused:
                impatient.session_info(fleet.sessions[at].session_id)
        assert refused.value.replica is None  # no replica answered it
        print(f"\nduring the outage: {refused.value}")

    rounds = [fleet.round(event_at=at, event=kill)]
    rounds.append(fleet.round())
    restarter.join()
    report("SIGKILL", timing["back"] - timing["killed"], rounds, hit)
    assert all(fleet.streams[i].reconnects > 0 for i in hit)
    for _ in range(9):
        fleet.round()
    assert all(fleet.streams[i].reconnects == 0 for i in range(SESSIONS) if i not in hit)
    infos = [fleet.client.session_info(s.session_id) for s in fleet.sessions]
    assert [info.last_sequence for info in infos] == [fleet.k] * SESSIONS


def test_a_drained_replica_says_not_serving_exits_0_and_its_sessions_continue_bit_for_bit(fleet: Fleet) -> None:
    fleet.round()
    at = next(i for i in range(SESSIONS // 3, SESSIONS) if fleet.home[fleet.sessions[i].session_id] != fleet.killed)
    victim_name = fleet.home[fleet.sessions[at].session_id]
    victim, drained = fleet.replicas[victim_name], fleet.on(victim_name)
    assert victim.address is not None
    direct = grpc.insecure_channel(victim.address)
    watch = health_pb2_grpc.HealthStub(direct).Watch(health_pb2.HealthCheckRequest(service=""), timeout=30)
    assert next(watch).status == health_pb2.HealthCheckResponse.SERVING
    exits: list[int | None] = []
    timing: dict[str, float] = {}

    def drain_and_restart() -> None:
        timing["signalled"] = time.monotonic()
        exits.append(victim.terminate(timeout=20))
        victim.start()
        timing["back"] = time.monotonic()

    restarter = threading.Thread(target=drain_and_restart)

    def drain() -> None:
        restarter.start()
        # What a load balancer's probe sees while the replica drains.
        assert next(watch).status == health_pb2.HealthCheckResponse.NOT_SERVING

    rounds = [fleet.round(event_at=at, event=drain)]
    # Its open streams are served through the grace period; the next round
    # after the restart reopens them.
    restarter.join()
    rounds.append(fleet.round())
    watch.cancel()
    direct.close()
    assert exits == [0]
    assert all(fleet.streams[i].reconnects > 0 for i in drained)
    report("SIGTERM", timing["back"] - timing["signalled"], rounds, drained)
    for _ in range(4):
        fleet.round()
    infos = [fleet.client.session_info(s.session_id) for s in fleet.sessions]
    assert [info.last_sequence for info in infos] == [fleet.k] * SESSIONS
