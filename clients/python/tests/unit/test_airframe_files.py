"""Airframe files as the server's `AirframeModel`."""

from pathlib import Path

import pytest

from skyhold import airframe_message, convert, load_airframe

AIRFRAMES = Path(__file__).resolve().parents[4] / "airframes"


def test_every_shipped_airframe_file_loads_with_every_field_set():
    for path in sorted(AIRFRAMES.glob("*.toml")):
        m = load_airframe(path)
        assert m.name == path.stem
        assert m.inertia.HasField("jxz") and m.trim.HasField("airspeed")
        assert m.moments.HasField("c_l_delta_r") and m.moments.HasField("c_n_beta")
        assert m.surfaces.rudder.HasField("max")


def test_the_coefficients_keep_their_values_and_unknown_keys_are_refused():
    m = load_airframe(AIRFRAMES / "aerosonde.toml")
    assert m.moments.c_m_delta_e == -0.99 and m.inertia.jx == 0.8244
    assert m.surfaces.aileron.max == pytest.approx(0.4363323129985824)
    with pytest.raises(ValueError, match="unknown airframe key"):
        airframe_message({"name": "x", "wings": {}})
    with pytest.raises(ValueError, match="invalid airframe"):
        airframe_message({"name": "x", "moments": {"C_l_nope": 1.0}})


def test_a_create_request_carries_the_airframe():
    request = convert.create_session_request("composite", "default", None, None,
                                             {"name": "mine", "inertia": {"jx": 1.0}})
    assert request.airframe.name == "mine" and request.airframe.inertia.jx == 1.0
    assert not request.airframe.inertia.HasField("jy")
