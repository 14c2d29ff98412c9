"""An in-process ControlService that keeps the sequence-number contract and
fails on cue, to test the client's retries, reconnects and error parsing
without the real server.

Its "controller" is a counter: `command.aileron` is the number of steps taken,
so a test sees at once whether a retry stepped twice.
"""

from __future__ import annotations

import threading
import time
from concurrent import futures
from dataclasses import dataclass, field
from typing import Optional

import grpc
from google.protobuf import any_pb2
from google.rpc import code_pb2, error_details_pb2, status_pb2
from grpc_status import rpc_status

from skyhold.routing import REPLICA_HEADER
from skyhold.v1 import control_service_pb2 as pb
from skyhold.v1 import control_service_pb2_grpc as pb_grpc
from skyhold.v1 import types_pb2


def rich_status(code: grpc.StatusCode, message: str, violations: list[tuple[str, str]]) -> grpc.Status:
    bad = error_details_pb2.BadRequest(
        field_violations=[error_details_pb2.BadRequest.FieldViolation(field=f, description=d) for f, d in violations]
    )
    detail = any_pb2.Any()
    detail.Pack(bad)
    status = status_pb2.Status(code=getattr(code_pb2, code.name), message=message, details=[detail])
    return rpc_status.to_status(status)


@dataclass
class Fault:
    """What the next matching call does instead of answering normally.

    `lose_answer`: step for real, then fail, as if the answer were lost.
    `stall`: sleep this long before answering (to trip client deadlines).
    """

    code: grpc.StatusCode = grpc.StatusCode.UNAVAILABLE
    lose_answer: bool = False
    stall: float = 0.0


@dataclass
class FakeSession:
    info: pb.SessionInfo
    steps: int = 0
    last_sequence: int = 0
    cached: Optional[pb.StepResponse] = None


@dataclass
class FakeService(pb_grpc.ControlServiceServicer):
    sessions: dict[str, FakeSession] = field(default_factory=dict)
    faults: list[Fault] = field(default_factory=list)
    received: list[pb.StepRequest] = field(default_factory=list)
    metadata_seen: list[tuple[tuple[str, str], ...]] = field(default_factory=list)
    streams_opened: int = 0
    replica: str = "fake-replica"
    lock: threading.Lock = field(default_factory=threading.Lock)

    def _seen(self, context: grpc.ServicerContext) -> None:
        """Keeps the call's metadata and names the replica, as the server does."""
        self.metadata_seen.append(tuple(context.invocation_metadata()))
        context.send_initial_metadata(((REPLICA_HEADER, self.replica),))

    def _fault(self) -> Optional[Fault]:
        with self.lock:
            return self.faults.pop(0) if self.faults else None

    def _apply(self, request: pb.StepRequest) -> tuple[Optional[pb.StepResponse], Optional[grpc.Status]]:
        with self.lock:
            self.received.append(request)
            session = self.sessions.get(request.session_id)
            if session is None:
                return None, rich_status(grpc.StatusCode.NOT_FOUND, f"session {request.session_id!r} not found", [])
            if not request.dt > 0:
                return None, rich_status(grpc.StatusCode.INVALID_ARGUMENT, "bad dt", [("dt", "must be positive")])
            if request.sequence == session.last_sequence and session.cached is not None:
                return session.cached, None
            if request.sequence < session.last_sequence:
                return None, rich_status(grpc.StatusCode.FAILED_PRECONDITION, "sequence went backwards", [("sequence", "lower")])
            session.steps += 1
            session.last_sequence = request.sequence
            session.cached = pb.StepResponse(
                session_id=request.session_id,
                sequence=request.sequence,
                step_index=session.steps,
                command=types_pb2.Surfaces(aileron=float(session.steps), elevator=request.attitude.roll),
                compute_time_ns=time.perf_counter_ns(),
            )
            return session.cached, None

    def add(self, session_id: str) -> None:
        self.sessions[session_id] = FakeSession(pb.SessionInfo(session_id=session_id, kind=pb.CONTROLLER_KIND_COMPOSITE, preset="default"))

    # Unary -------------------------------------------------------------------

    def CreateSession(self, request, context):
        self._seen(context)
        fault = self._fault()
        if request.session_id in self.sessions:
            context.abort_with_status(rich_status(grpc.StatusCode.ALREADY_EXISTS, "exists", [("session_id", "taken")]))
        if request.config.composite.tracking.ke1.HasField("roll") and request.config.composite.tracking.ke1.roll < 0:
            context.abort_with_status(
                rich_status(
                    grpc.StatusCode.INVALID_ARGUMENT,
                    "invalid configuration",
                    [("config.composite.tracking.ke1.roll", "must be positive")],
                )
            )
        session_id = request.session_id or f"s{len(self.sessions) + 1}"
        self.add(session_id)
        self.sessions[session_id].info.config.CopyFrom(request.config)
        if fault is not None and fault.lose_answer:
            context.abort(fault.code, "answer lost")
        return pb.CreateSessionResponse(session=self.sessions[session_id].info)

    def GetSession(self, request, context):
        self._seen(context)
        session = self.sessions.get(request.session_id)
        if session is None:
            context.abort_with_status(rich_status(grpc.StatusCode.NOT_FOUND, "not found", []))
        info = pb.SessionInfo()
        info.CopyFrom(session.info)
        info.step_count = session.steps
        info.last_sequence = session.last_sequence
        return pb.GetSessionResponse(session=info)

    def ListSessions(self, request, context):
        ids = sorted(self.sessions)
        start = int(request.page_token or 0)
        size = request.page_size or 100
        page = ids[start : start + size]
        token = str(start + size) if start + size < len(ids) else ""
        return pb.ListSessionsResponse(
            sessions=[self.sessions[i].info for i in page], next_page_token=token, total_sessions=len(ids)
        )

    def DeleteSession(self, request, context):
        fault = self._fault()
        if self.sessions.pop(request.session_id, None) is None:
            context.abort_with_status(rich_status(grpc.StatusCode.NOT_FOUND, "not found", []))
        if fault is not None and fault.lose_answer:
            context.abort(fault.code, "answer lost")
        return pb.DeleteSessionResponse()

    def Step(self, request, context):
        self._seen(context)
        fault = self._fault()
        if fault is not None and fault.stall:
            time.sleep(fault.stall)
        if fault is not None and not fault.lose_answer and not fault.stall:
            context.abort(fault.code, "injected")
        response, status = self._apply(request)
        if fault is not None and fault.lose_answer:
            context.abort(fault.code, "answer lost")
        if status is not None:
            context.abort_with_status(status)
        return response

    def StepBatch(self, request, context):
        self._seen(context)
        return self._batch(request)

    def _batch(self, request: pb.StepBatchRequest) -> pb.StepBatchResponse:
        results = []
        for step in request.steps:
            response, status = self._apply(step)
            if status is None:
                results.append(pb.StepBatchResult(step=response))
            else:
                error = types_pb2.StepError(code=status.code.value[0], message=status.details)
                error.field_violations.add(field="dt", description="must be positive")
                results.append(pb.StepBatchResult(error=error))
        return pb.StepBatchResponse(results=results)

    # Streams -----------------------------------------------------------------

    def StepStream(self, request_iterator, context):
        self._seen(context)
        with self.lock:
            self.streams_opened += 1
        for item in request_iterator:
            fault = self._fault()
            if fault is not None and fault.stall:
                time.sleep(fault.stall)
                if not context.is_active():
                    return
            if fault is not None and not fault.lose_answer and not fault.stall:
                context.abort(fault.code, "injected")
            response, status = self._apply(item.step)
            if fault is not None and fault.lose_answer:
                context.abort(fault.code, "answer lost")
            if status is None:
                yield pb.StepStreamResponse(step=response)
            else:
                error = types_pb2.StepError(code=status.code.value[0], message=status.details)
                error.field_violations.add(field="dt", description="must be positive")
                yield pb.StepStreamResponse(error=error)

    def StepBatchStream(self, request_iterator, context):
        self._seen(context)
        for item in request_iterator:
            yield pb.StepBatchStreamResponse(batch=self._batch(item.batch))


class FakeServer:
    """The fake on 127.0.0.1 and a free port."""

    def __init__(self) -> None:
        self.service = FakeService()
        self.server = grpc.server(futures.ThreadPoolExecutor(max_workers=8))
        pb_grpc.add_ControlServiceServicer_to_server(self.service, self.server)
        self.port = self.server.add_insecure_port("127.0.0.1:0")
        self.address = f"127.0.0.1:{self.port}"

    def __enter__(self) -> "FakeServer":
        self.server.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.stop(grace=None)
