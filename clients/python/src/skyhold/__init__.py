"""Python client for skyhold: stateful attitude-controller sessions for
fixed-wing drones over gRPC.

    from skyhold import Client, LocalServer, attitude_deg

    with LocalServer() as server, Client(server.address) as client:
        with client.create_session("composite") as session:
            result = session.step(0.01, attitude_deg(1, 2, 0), attitude_deg(20, 2, 0))
            print(result.command)  # aileron, elevator, rudder in rad

Everything is in SI units (rad, rad/s, s, m/s); `deg`, `rad` and
`attitude_deg` convert for people who think in degrees. The generated stubs
of the contract are in `skyhold.v1`.
"""

from skyhold.aio import AsyncBatchStream, AsyncClient, AsyncSession, AsyncSessionStream, AsyncStepStream
from skyhold.airframe import airframe_message, load_airframe
from skyhold.client import Client, Session
from skyhold.errors import (
    AlreadyExists,
    Cancelled,
    DeadlineExceeded,
    FailedPrecondition,
    FieldViolation,
    Internal,
    InvalidArgument,
    NotFound,
    PermissionDenied,
    ResourceExhausted,
    SkyholdError,
    Unauthenticated,
    Unavailable,
)
from skyhold.formation import Formation, FormationAnswer
from skyhold.result import SessionInfo, StepResult
from skyhold.retry import NO_RETRY, RetryPolicy
from skyhold.server import LocalServer, ServerError
from skyhold.stream import BatchStream, SessionStream, StepStream
from skyhold.units import attitude_deg, deg, rad

__version__ = "0.1.0"

__all__ = [
    "AlreadyExists",
    "AsyncBatchStream",
    "AsyncClient",
    "AsyncSession",
    "AsyncSessionStream",
    "AsyncStepStream",
    "BatchStream",
    "Cancelled",
    "Client",
    "DeadlineExceeded",
    "FailedPrecondition",
    "FieldViolation",
    "Formation",
    "FormationAnswer",
    "Internal",
    "InvalidArgument",
    "LocalServer",
    "NO_RETRY",
    "NotFound",
    "PermissionDenied",
    "ResourceExhausted",
    "RetryPolicy",
    "ServerError",
    "Session",
    "SessionInfo",
    "SessionStream",
    "SkyholdError",
    "StepResult",
    "StepStream",
    "Unauthenticated",
    "Unavailable",
    "airframe_message",
    "attitude_deg",
    "deg",
    "load_airframe",
    "rad",
]
