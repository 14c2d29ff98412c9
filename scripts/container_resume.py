"""SIGKILL a skyhold container mid-stream and start it again on its volume:
every session resumes where it was, bit for bit, once the Python client has
re-sent what the server had not committed. The twins run on a local server
(SKYHOLD_BIN, sessions in memory) that never stops.

    python scripts/container_resume.py HOST:PORT CONTAINER

Run by scripts/test_container.sh."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import skyhold
from skyhold import Client, LocalServer

# The compliance suite's reproducible flight (a UAV rolling into a turn).
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "clients/python/tests/compliance"))
from compliance_support import scripted_inputs  # noqa: E402

STEPS = scripted_inputs(400)

ADDR, CONTAINER = sys.argv[1], sys.argv[2]
# Reconnects through a restart: patient enough for the container to start.
PATIENT = skyhold.RetryPolicy(max_attempts=60, initial_backoff=0.1, max_backoff=0.5)


def podman(*args: str) -> None:
    subprocess.run(["podman", *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def wait_healthy() -> None:
    for _ in range(120):
        if subprocess.run(["podman", "healthcheck", "run", CONTAINER], capture_output=True).returncode == 0:
            return
        time.sleep(0.5)
    raise SystemExit(f"{CONTAINER} not healthy after restart")


kinds = ["composite", "backstepping", "cascade"]
with LocalServer() as twin_server, Client(ADDR, retry=PATIENT) as client:
    assert twin_server.address is not None
    with Client(twin_server.address) as twins:
        sessions = [client.create_session(kind, session_id=f"resume-{kind}") for kind in kinds]
        twin_sessions = [twins.create_session(kind, session_id=f"resume-{kind}") for kind in kinds]
        streams = [s.stream() for s in sessions]
        for k in range(1, 201):
            got = [stream.step(**STEPS[k - 1]) for stream in streams]
            assert got == [t.step(**STEPS[k - 1]) for t in twin_sessions], f"step {k}"
        kept = sum(s.unsettled for s in sessions)
        podman("kill", CONTAINER)
        podman("start", CONTAINER)
        wait_healthy()
        restored = [client.session_info(s.session_id).last_sequence for s in sessions]
        for k in range(201, 401):
            got = [stream.step(**STEPS[k - 1]) for stream in streams]
            assert got == [t.step(**STEPS[k - 1]) for t in twin_sessions], f"step {k} after the restart"
        for stream in streams:
            stream.close()
        final = [client.session_info(s.session_id).last_sequence for s in sessions]
        assert final == [400] * len(kinds), final
        for s in sessions:
            s.delete()
print(
    f"test-container: killed at step 200 (the client kept {kept} uncommitted requests), "
    f"restored at {restored}, resumed bit for bit to step 400"
)
