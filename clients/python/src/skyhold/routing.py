"""Routing through a replica set: the key a router hashes on, and the
replica that answered.

Every call names its routing key in the `x-skyhold-route` metadata: the
session id for a call on one session (CreateSession too, when the caller
picks the id, so that the session is created where its later calls go),
and for a batch the route the caller gives (a formation id), by default its
first session's id. A router (deploy/nginx/) hashes on it, so one key always
reaches one replica; each response names that replica in
`x-skyhold-replica` (the server's `--replica-name`). A call with no key
(a create whose id the server picks, ListSessions) goes wherever the
router sends an empty key. Shared by the sync and asyncio clients.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from skyhold.v1 import control_service_pb2 as pb

ROUTE_HEADER = "x-skyhold-route"
REPLICA_HEADER = "x-skyhold-replica"

Metadata = tuple[tuple[str, str], ...]


def _is_header_value(text: str) -> bool:
    # gRPC metadata values are printable ASCII.
    return bool(text) and all(" " <= c <= "~" for c in text)


def check_route(route: str | None) -> str | None:
    """A route the caller gave: None, or a non-empty printable ASCII text."""
    if route is not None and not (isinstance(route, str) and _is_header_value(route)):
        raise ValueError(f"route must be a non-empty printable ASCII string, got {route!r}")
    return route


def session_route(session_id: str | None) -> str | None:
    """The route of a call on `session_id`; none for an id no header can
    carry (the server refuses such an id with INVALID_ARGUMENT anyway)."""
    return session_id if session_id and _is_header_value(session_id) else None


def batch_route(steps: Sequence[pb.StepRequest], route: str | None) -> str | None:
    """The route of a batch: the caller's, else its first session's id."""
    if route is not None:
        return check_route(route)
    return session_route(steps[0].session_id) if steps else None


def routed(metadata: Metadata, route: str | None) -> Metadata:
    """The call metadata with the routing key, if any."""
    return metadata if route is None else (*metadata, (ROUTE_HEADER, route))


def replica_of(*metadata: Iterable[tuple[str, object]] | None) -> str | None:
    """The replica named in the first of `metadata` that names one (a
    response's headers; an error's trailers, where gRPC puts the headers of
    an answer that is an error alone)."""
    for pairs in metadata:
        for key, value in pairs or ():
            if key == REPLICA_HEADER:
                return value.decode() if isinstance(value, bytes) else str(value)
    return None
