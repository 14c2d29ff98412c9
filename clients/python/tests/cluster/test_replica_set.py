"""Three replicas sharing their sessions through Redis, behind nginx
(deploy/nginx/skyhold.conf), from the Python client: 300 sessions created
and streamed through nginx, each routed by its id to one replica and the
sessions spread over all three; a replica killed with SIGKILL mid-stream,
whose sessions its clients continue on the others once the leases run out
(their replay filling in what was not committed), then another drained
with SIGTERM, whose sessions continue elsewhere at once with nothing lost;
every answer bit for bit the same as a twin's on a server that never
stopped.

The failover pauses are printed, not asserted. `make test-cluster` runs
this; it needs nginx and redis-server (.ci/run installs them).
"""

from __future__ import annotations

import statistics
import threading
import time
from collections import Counter
from collections.abc import Callable, Collection, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import grpc
import pytest
from cluster_support import Nginx, Redis, replica
from flight_inputs import flight, free_port
from grpc_health.v1 import health_pb2, health_pb2_grpc

from skyhold import NO_RETRY, Client, LocalServer, RetryPolicy, Session, SessionStream, Unavailable

SESSIONS = 300
NAMES = ["replica-0", "replica-1", "replica-2"]
KINDS = ["composite", "backstepping", "cascade"]
# Clients ride out a failover (a lease of 2 s at most) by retrying.
PATIENT = RetryPolicy(max_attempts=80, initial_backoff=0.05, max_backoff=0.25)


@dataclass
class Fleet:
    replicas: dict[str, LocalServer]
    redis: Redis
    nginx: Nginx
    client: Client
    twin_client: Client
    sessions: list[Session] = field(default_factory=list)
    twins: list[Session] = field(default_factory=list)
    streams: list[SessionStream] = field(default_factory=list)
    home: dict[str, str] = field(default_factory=dict)
    k: int = 0
    down: list[str] = field(default_factory=list)

    def on(self, name: str) -> list[int]:
        """The indices of the sessions that live on replica `name`."""
        return [i for i, s in enumerate(self.sessions) if self.home[s.session_id] == name]

    def round(
        self,
        event_at: int | None = None,
        event: Callable[[], None] | None = None,
        moving: Collection[int] = (),
    ) -> dict[int, float]:
        """Steps every session once over its stream, `event` first run just
        before session `event_at`; checks each answer against its twin's and
        the replica against the session's home, except for the sessions
        `moving`, which get a new home (a replica that is up). Returns how
        long each session's step took."""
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
            if i in moving:
                assert stream.replica in NAMES and stream.replica not in self.down, stream.replica
                self.home[session.session_id] = stream.replica
            assert stream.replica == self.home[session.session_id], f"{session.session_id} moved"
        return took


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    root = tmp_path_factory.mktemp("cluster")
    ports = [free_port() for _ in NAMES]
    redis = Redis(root / "redis", free_port())
    replicas = {name: replica(redis, name, port) for name, port in zip(NAMES, ports, strict=True)}
    nginx = Nginx(root / "nginx", ports, free_port())
    twin_server = LocalServer()
    try:
        redis.start()
        for server in replicas.values():
            server.start()
        nginx.start()
        twin_server.start()
        assert twin_server.address is not None
        with Client(nginx.address, retry=PATIENT) as client, Client(twin_server.address) as twin_client:
            fleet = Fleet(replicas, redis, nginx, client, twin_client)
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
        redis.stop()


def report(what: str, rounds: list[dict[int, float]], hit: list[int], homes: Counter[str]) -> None:
    """Prints each hit session's pause (its longest step from the event on)
    and where the sessions went."""
    stalls = [max(took[i] for took in rounds) for i in hit]
    print(
        f"\n{what}: the pause of its {len(stalls)} sessions: "
        f"p50 {statistics.median(stalls):.3f} s, max {max(stalls):.3f} s; now on {dict(sorted(homes.items()))}"
    )


def test_each_session_stays_on_one_replica_and_the_sessions_spread_over_all_three(fleet: Fleet) -> None:
    for _ in range(10):
        fleet.round()
    spread = Counter(fleet.home.values())
    print(f"\nsessions per replica: {dict(sorted(spread.items()))}")
    assert set(spread) == set(NAMES), spread
    assert all(stream.reconnects == 0 for stream in fleet.streams)


def test_a_replica_killed_mid_stream_has_its_sessions_continued_on_the_others_bit_for_bit(
    fleet: Fleet,
) -> None:
    for _ in range(5):
        fleet.round()
    at = SESSIONS // 2
    victim_name = fleet.home[fleet.sessions[at].session_id]
    victim, hit = fleet.replicas[victim_name], fleet.on(victim_name)
    # Commits lag by 2 s: the kill loses answers that only the replay brings back.
    assert any(fleet.sessions[i].unsettled > 0 for i in hit)

    def kill() -> None:
        victim.kill()
        fleet.down.append(victim_name)
        # nginx sends its keys to another replica, which answers UNAVAILABLE
        # naming the dead holder until the session's lease runs out.
        with Client(fleet.nginx.address, retry=NO_RETRY) as impatient:
            with pytest.raises(Unavailable, match=f'held by replica "{victim_name}"') as refused:
                impatient.session_info(fleet.sessions[at].session_id)
        assert refused.value.replica in NAMES and refused.value.replica != victim_name
        print(f"\nduring the failover: {refused.value}")

    # The hit sessions stepped before the kill move in the next round.
    rounds = [fleet.round(event_at=at, event=kill, moving=hit)]
    rounds.append(fleet.round(moving=hit))
    report("SIGKILL", rounds, hit, Counter(fleet.home[fleet.sessions[i].session_id] for i in hit))
    assert all(fleet.streams[i].reconnects > 0 for i in hit)
    for _ in range(9):
        fleet.round()
    assert all(fleet.streams[i].reconnects == 0 for i in range(SESSIONS) if i not in hit)
    infos = [fleet.client.session_info(s.session_id) for s in fleet.sessions]
    assert [info.last_sequence for info in infos] == [fleet.k] * SESSIONS


def test_a_drained_replica_says_not_serving_exits_0_and_its_sessions_continue_elsewhere_with_nothing_lost(
    fleet: Fleet,
) -> None:
    fleet.round()
    survivors = [name for name in NAMES if name not in fleet.down]
    at = next(i for i in range(SESSIONS // 3, SESSIONS) if fleet.home[fleet.sessions[i].session_id] in survivors)
    victim_name = fleet.home[fleet.sessions[at].session_id]
    victim, drained = fleet.replicas[victim_name], fleet.on(victim_name)
    assert victim.address is not None
    direct = grpc.insecure_channel(victim.address)
    watch = health_pb2_grpc.HealthStub(direct).Watch(health_pb2.HealthCheckRequest(service=""), timeout=30)
    assert next(watch).status == health_pb2.HealthCheckResponse.SERVING
    exits: list[int | None] = []

    def drain() -> None:
        exits.append(victim.terminate(timeout=20))

    drainer = threading.Thread(target=drain)

    def start_draining() -> None:
        drainer.start()
        # What a load balancer's probe sees while the replica drains.
        assert next(watch).status == health_pb2.HealthCheckResponse.NOT_SERVING

    rounds = [fleet.round(event_at=at, event=start_draining, moving=drained)]
    # Its open streams are served through the grace period; once it has
    # exited, its sessions are in Redis at their last step, their leases
    # given back: nothing to replay.
    drainer.join()
    watch.cancel()
    direct.close()
    assert exits == [0]
    fleet.down.append(victim_name)
    infos = [fleet.client.session_info(fleet.sessions[i].session_id) for i in drained]
    assert [info.last_sequence for info in infos] == [fleet.k] * len(drained)
    rounds.append(fleet.round(moving=drained))
    assert all(fleet.streams[i].reconnects > 0 for i in drained)
    report("SIGTERM", rounds, drained, Counter(fleet.home[fleet.sessions[i].session_id] for i in drained))
    for _ in range(4):
        fleet.round()
    infos = [fleet.client.session_info(s.session_id) for s in fleet.sessions]
    assert [info.last_sequence for info in infos] == [fleet.k] * SESSIONS
