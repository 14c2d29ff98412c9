"""StepFormation from numpy arrays: every row answers what a unary step of a
twin session answers, bit for bit; a bad or unknown row answers its own
error and the others step; a malformed formation is refused whole."""

import threading
import time

import grpc
import numpy as np
import pytest
from compliance_support import scripted_inputs, unique_id

import skyhold
from skyhold.v1 import formation_pb2 as fpb

KINDS = ("composite", "backstepping", "cascade", "indi")


def _columns(steps: list[dict]) -> dict:
    """One row per step: the arrays a simulator would hold."""
    return {
        "dt": np.array([s["dt"] for s in steps]),
        "attitude": np.array([s["attitude"] for s in steps]),
        "reference": np.array([s["reference"] for s in steps]),
        "gyro": np.array([s["gyro"] for s in steps]),
        "airspeed": np.array([s["airspeed"] for s in steps]),
    }


def test_every_row_answers_what_a_unary_step_answers(client, sessions):
    rows = 12
    wing = [sessions(KINDS[i % 4]) for i in range(rows)]
    solo = [sessions(KINDS[i % 4]) for i in range(rows)]
    flights = [scripted_inputs(6, seed=i) for i in range(rows)]
    with client.formation(wing, estimates=True) as formation:
        assert len(formation) == rows
        assert formation.open_errors == {}
        assert list(formation.next_sequence) == [1] * rows
        for k in range(6):
            answer = formation.step(**_columns([flights[i][k] for i in range(rows)]))
            assert answer.errors == {}
            assert answer.command.shape == (rows, 3)
            assert answer.estimates is not None and answer.estimates["effectiveness"].shape == (rows, 3, 3)
            for i in range(rows):
                s = flights[i][k]
                unary = solo[i].step(s["dt"], s["attitude"], s["reference"], gyro=s["gyro"], airspeed=s["airspeed"])
                assert answer.command[i].tobytes() == np.asarray(unary.command, dtype="<f8").tobytes()
                assert tuple(answer.saturated[i]) == tuple(unary.saturated)
                assert answer.step_index[i] == unary.step_index == k + 1
                assert bool(answer.fault_observable[i]) == unary.fault_observable
                assert answer.estimates["attitude"][i].tobytes() == np.asarray(unary.attitude, "<f8").tobytes()
        assert list(formation.next_sequence) == [7] * rows
    for session in wing:
        assert session.get().last_sequence == 6


def test_a_bad_or_unknown_row_answers_its_error_and_the_others_step(client, sessions):
    wing = [sessions("composite") for _ in range(4)]
    ghost = unique_id("ghost")
    ids = [s.session_id for s in wing] + [ghost]
    with client.formation(ids) as formation:
        assert list(formation.open_errors) == [4]
        assert isinstance(formation.open_errors[4], skyhold.NotFound)
        columns = _columns([scripted_inputs(1)[0]] * 5)
        columns["dt"] = np.array([0.01, 0.01, -1.0, 0.01, 0.01])
        answer = formation.step(**columns)
        assert sorted(answer.errors) == [2, 4]
        bad = answer.errors[2]
        assert isinstance(bad, skyhold.InvalidArgument) and bad.index == 2
        assert [v.field for v in bad.field_violations] == ["rows[2].dt"]
        assert isinstance(answer.errors[4], skyhold.NotFound)
        assert list(answer.ok) == [True, True, False, True, False]
        assert np.isnan(answer.command[2]).all() and np.isfinite(answer.command[0]).all()
        with pytest.raises(skyhold.InvalidArgument):
            answer.raise_for_errors()
        # The failed rows keep their sequence; the others moved on.
        assert list(formation.next_sequence) == [2, 2, 1, 2, 1]
        columns["dt"] = np.full(5, 0.01)
        again = formation.step(**columns)
        assert sorted(again.errors) == [4]
        assert list(again.step_index[:4]) == [2, 2, 1, 2]
    assert wing[2].get().last_sequence == 1


def _watchdogs() -> int:
    return sum(1 for t in threading.enumerate() if t.name == "skyhold-stream-watchdog")


def test_a_malformed_formation_is_refused_whole(client, sessions):
    a = sessions("backstepping")
    before = _watchdogs()
    with pytest.raises(skyhold.InvalidArgument) as refused:
        client.formation([a.session_id, a.session_id])
    assert [v.field for v in refused.value.field_violations] == ["open.session_ids[1]"]
    # The refused formation leaves no thread behind.
    deadline = time.monotonic() + 5
    while _watchdogs() > before and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _watchdogs() <= before
    with client.formation([a]) as formation:
        with pytest.raises(ValueError, match="attitude must have shape"):
            formation.step(0.01, np.zeros((2, 3)), np.zeros((1, 3)))
    # A column of the wrong length, sent past the client's checks.
    call = client.stub.StepFormation(
        iter(
            [
                fpb.StepFormationRequest(
                    open=fpb.FormationOpen(session_ids=[a.session_id])
                ),
                fpb.StepFormationRequest(
                    step=fpb.FormationStep(
                        sequence=np.array([1], "<u8").tobytes(),
                        dt=np.array([0.01]).tobytes(),
                        attitude=np.zeros(2).tobytes(),
                        reference=np.zeros(3).tobytes(),
                    )
                ),
            ]
        ),
        metadata=client.metadata,
        timeout=10,
    )
    assert next(call).WhichOneof("message") == "opened"
    with pytest.raises(grpc.RpcError) as ended:
        next(call)
    assert ended.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "step.attitude" in ended.value.details()
    assert a.get().last_sequence == 0
