"""Conversions between plain Python/numpy values and the `skyhold.v1` messages.

Vectors are taken as any 3 numbers (tuple, list, numpy array) or the matching
message, in SI units: attitude and its reference in rad as (roll, pitch, yaw),
rates in rad/s as (p, q, r), airspeed in m/s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, cast

import numpy as np
from google.protobuf import json_format
from google.protobuf.message import Message

from skyhold.v1 import config_pb2, control_service_pb2, types_pb2

Vector = Sequence[float] | np.ndarray | types_pb2.Attitude | types_pb2.BodyRates
ConfigLike = Mapping[str, Any] | Message | None

KINDS = {
    "composite": control_service_pb2.CONTROLLER_KIND_COMPOSITE,
    "backstepping": control_service_pb2.CONTROLLER_KIND_BACKSTEPPING,
    "cascade": control_service_pb2.CONTROLLER_KIND_CASCADE,
    "indi": control_service_pb2.CONTROLLER_KIND_INDI,
}
_CONFIG_MESSAGES = {
    "composite": config_pb2.CompositeConfig,
    "backstepping": config_pb2.BacksteppingConfig,
    "cascade": config_pb2.CascadeConfig,
    "indi": config_pb2.IndiConfig,
}


def kind_value(kind: str | int) -> control_service_pb2.ControllerKind.ValueType:
    """The `ControllerKind` of "composite", "backstepping", "cascade" or "indi"."""
    if isinstance(kind, int):
        return cast("control_service_pb2.ControllerKind.ValueType", kind)
    try:
        return KINDS[kind.lower()]
    except KeyError:
        raise ValueError(f"unknown controller kind {kind!r}; expected one of {sorted(KINDS)}") from None


def kind_name(value: int) -> str:
    """"composite", "backstepping", "cascade" or "indi" ("unspecified" otherwise)."""
    for name, kind in KINDS.items():
        if kind == value:
            return name
    return "unspecified"


def _three(value: Any, name: str) -> tuple[float, float, float]:
    if type(value) is not tuple and isinstance(value, np.ndarray):
        value = value.tolist()
    try:
        x, y, z = value
    except TypeError:
        raise TypeError(f"{name} must be 3 numbers, got {type(value).__name__}") from None
    except ValueError:
        raise ValueError(f"{name} must be 3 numbers, got {len(value)}") from None
    return float(x), float(y), float(z)


def attitude(value: Vector, name: str = "attitude") -> types_pb2.Attitude:
    """An `Attitude` from (roll, pitch, yaw) in rad (or rad/s for rates of it)."""
    if isinstance(value, types_pb2.Attitude):
        return value
    roll, pitch, yaw = _three(value, name)
    return types_pb2.Attitude(roll=roll, pitch=pitch, yaw=yaw)


def body_rates(value: Vector, name: str = "gyro") -> types_pb2.BodyRates:
    """A `BodyRates` from (p, q, r) in rad/s."""
    if isinstance(value, types_pb2.BodyRates):
        return value
    p, q, r = _three(value, name)
    return types_pb2.BodyRates(p=p, q=q, r=r)


def step_request(
    session_id: str,
    sequence: int,
    dt: float,
    attitude_: Vector,
    reference: Vector,
    *,
    gyro: Vector | None = None,
    airspeed: float | None = None,
    reference_rates: Vector | None = None,
) -> control_service_pb2.StepRequest:
    """A `StepRequest`; the optional inputs are left unset when None."""
    request = control_service_pb2.StepRequest()
    fill_step_request(
        request, session_id, sequence, dt, attitude_, reference, gyro, airspeed, reference_rates
    )
    return request


def fill_step_request(
    request: control_service_pb2.StepRequest,
    session_id: str,
    sequence: int,
    dt: float,
    attitude_: Vector,
    reference: Vector,
    gyro: Vector | None,
    airspeed: float | None,
    reference_rates: Vector | None,
) -> None:
    """Fills an empty `StepRequest` in place (also one inside a stream message,
    which saves copying it in). Values are checked before anything is set."""
    # Converting first keeps a bad vector from leaving a half-filled message;
    # filling in place costs half of building sub-messages and copying them,
    # and this runs once per step.
    dt = float(dt)
    att = attitude_ if isinstance(attitude_, types_pb2.Attitude) else _three(attitude_, "attitude")
    ref = reference if isinstance(reference, types_pb2.Attitude) else _three(reference, "reference")
    rates = gyro if gyro is None or isinstance(gyro, types_pb2.BodyRates) else _three(gyro, "gyro")
    speed = None if airspeed is None else float(airspeed)
    ref_rates = (
        reference_rates
        if reference_rates is None or isinstance(reference_rates, types_pb2.Attitude)
        else _three(reference_rates, "reference_rates")
    )
    request.session_id = session_id
    request.sequence = sequence
    request.dt = dt
    _put_attitude(request.attitude, att)
    _put_attitude(request.reference, ref)
    if rates is not None:
        if isinstance(rates, tuple):
            g = request.gyro
            g.p, g.q, g.r = rates
        else:
            request.gyro.CopyFrom(rates)
    if speed is not None:
        request.airspeed = speed
    if ref_rates is not None:
        _put_attitude(request.reference_rates, ref_rates)


def _put_attitude(target: types_pb2.Attitude, value: tuple[float, float, float] | types_pb2.Attitude) -> None:
    if isinstance(value, tuple):
        target.roll, target.pitch, target.yaw = value
    else:
        target.CopyFrom(value)


def controller_config(kind: str, config: ConfigLike) -> config_pb2.ControllerConfig | None:
    """A `ControllerConfig` for `kind` from a nested dict of proto field names
    (`{"tracking": {"ke1": {"roll": 5.0}}}`, optionally wrapped as
    `{"composite": {...}}`), a `ControllerConfig`, or the kind's own message."""
    if config is None:
        return None
    if isinstance(config, config_pb2.ControllerConfig):
        return config
    name = kind.lower() if isinstance(kind, str) else kind_name(kind)
    if isinstance(config, Message):
        wrapped = config_pb2.ControllerConfig()
        for case, cls in _CONFIG_MESSAGES.items():
            if isinstance(config, cls):
                getattr(wrapped, case).CopyFrom(config)
                return wrapped
        raise TypeError(f"config must be a ControllerConfig or a kind's config message, got {type(config).__name__}")
    if not isinstance(config, Mapping):
        raise TypeError(f"config must be a dict or a proto message, got {type(config).__name__}")
    if len(config) == 1 and next(iter(config)) in _CONFIG_MESSAGES:
        body: Any = _json_ready(config)
    else:
        body = {name: _json_ready(config)}
    message = config_pb2.ControllerConfig()
    try:
        json_format.ParseDict(body, message)
    except json_format.ParseError as exc:
        raise ValueError(f"invalid {name} config: {exc}") from None
    return message


AirframeLike = Mapping[str, Any] | config_pb2.AirframeModel | None


def create_session_request(
    kind: str, preset: str, session_id: str | None, config: ConfigLike, airframe: AirframeLike = None
) -> control_service_pb2.CreateSessionRequest:
    """A `CreateSessionRequest`; without a `session_id` the server chooses one,
    `airframe` (an `AirframeModel`, or a dict in the airframe files' layout,
    see `skyhold.airframe`) describes the vehicle to the preset, and `config`
    (as `controller_config` takes it) overrides both."""
    request = control_service_pb2.CreateSessionRequest(
        session_id=session_id or "", kind=kind_value(kind), preset=preset or ""
    )
    message = controller_config(kind, config)
    if message is not None:
        request.config.CopyFrom(message)
    if airframe is not None:
        if not isinstance(airframe, config_pb2.AirframeModel):
            from skyhold.airframe import airframe_message

            airframe = airframe_message(airframe)
        request.airframe.CopyFrom(airframe)
    return request


def _json_ready(value: Any) -> Any:
    """Spells non-finite floats and numpy scalars the way the protobuf JSON
    parser wants them, so a NaN reaches the server (which names the field)."""
    if isinstance(value, Mapping):
        return {key: _json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(item) for item in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
    return value


def config_dict(config: config_pb2.ControllerConfig) -> dict[str, Any]:
    """The set case of a `ControllerConfig` as a nested dict of proto field names."""
    case = config.WhichOneof("kind")
    if case is None:
        return {}
    return json_format.MessageToDict(getattr(config, case), preserving_proto_field_name=True)


def vec(message: Any, fields: tuple[str, str, str]) -> np.ndarray:
    """A read-only array of three fields of a message."""
    array = np.array([getattr(message, name) for name in fields], dtype=float)
    array.flags.writeable = False
    return array


ATTITUDE = ("roll", "pitch", "yaw")
RATES = ("p", "q", "r")
SURFACES = ("aileron", "elevator", "rudder")


def matrix(message: config_pb2.EffectivenessMatrix) -> np.ndarray:
    """A read-only 3x3 array: rows p, q, r; columns aileron, elevator, rudder."""
    rows = (message.p, message.q, message.r)
    array = np.array([[row.aileron, row.elevator, row.rudder] for row in rows], dtype=float)
    array.flags.writeable = False
    return array
