"""The vehicle as the server's `AirframeModel`: read from an airframe TOML
file of the layout of the repository's `airframes/` (sections `[inertia]`,
`[geometry]`, `[atmosphere]`, `[trim]`, `[moments]` and, optionally,
`[surfaces]`), or from a dict of that layout.

    from skyhold import Client, load_airframe

    with Client(address) as client:
        session = client.create_session("composite", airframe=load_airframe("my_uav.toml"))

The server derives from it the surface limits, the trim airspeed, the nominal
control effectiveness and the gains of any controller kind. Keys are those of
the files (`C_l_delta_a`); the message spells the coefficients in lower case.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Mapping
from typing import Any

from google.protobuf import json_format

from skyhold.v1 import config_pb2

_SECTIONS = ("inertia", "geometry", "atmosphere", "trim", "moments", "surfaces")


def airframe_message(airframe: Mapping[str, Any]) -> config_pb2.AirframeModel:
    """The `AirframeModel` of a dict in the airframe files' layout. Unknown
    keys are an error (as the files' own parser has them); missing numbers
    are left unset, for the server to name."""
    body: dict[str, Any] = {}
    for key, value in airframe.items():
        if key in ("name", "source"):
            body[key] = value
        elif key == "moments":
            body[key] = {name.lower(): float(v) for name, v in value.items()}
        elif key in _SECTIONS:
            body[key] = {name: (dict(v) if isinstance(v, Mapping) else float(v)) for name, v in value.items()}
        else:
            raise ValueError(f"unknown airframe key {key!r} (expected name, source, {', '.join(_SECTIONS)})")
    message = config_pb2.AirframeModel()
    try:
        json_format.ParseDict(body, message)
    except json_format.ParseError as exc:
        raise ValueError(f"invalid airframe: {exc}") from None
    return message


def _toml() -> Any:
    # tomllib is in the standard library from Python 3.11; tomli is the same parser before.
    for name in ("tomllib", "tomli"):
        try:
            return importlib.import_module(name)
        except ModuleNotFoundError:
            continue
    raise RuntimeError("reading a TOML file needs Python 3.11 or later, or the `tomli` package")


def load_airframe(path: str | os.PathLike[str]) -> config_pb2.AirframeModel:
    """The `AirframeModel` of an airframe TOML file."""
    with open(path, "rb") as f:
        return airframe_message(_toml().load(f))
