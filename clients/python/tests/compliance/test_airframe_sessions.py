"""A session made from the vehicle's airframe file, through a real server."""

from pathlib import Path

import numpy as np
import pytest

from skyhold import InvalidArgument, load_airframe

AIRFRAMES = Path(__file__).resolve().parents[4] / "airframes"


def test_the_airframe_sets_the_model_and_the_gains(client):
    zagi = load_airframe(AIRFRAMES / "zagi_winglets.toml")
    with client.create_session("composite", airframe=zagi) as wing, client.create_session("composite") as default:
        nominal = wing.info.config["effectiveness"]["nominal"]
        assert nominal["q"]["elevator"] == pytest.approx(-191.4, abs=0.1)
        assert wing.info.config["surfaces"]["rudder"]["max"] == pytest.approx(zagi.surfaces.rudder.max)
        assert (wing.info.config["tracking"]["ke1"]["pitch"]
                > 1.5 * default.info.config["tracking"]["ke1"]["pitch"])
        result = wing.step(0.01, (0.0, 0.0254, 0.0), (0.1, 0.0254, 0.0), gyro=(0.0, 0.0, 0.0), airspeed=25.0)
        assert np.all(np.isfinite(result.command)) and np.allclose(result.reference, (0.1, 0.0254, 0.0))


def test_a_missing_airframe_field_is_named(client):
    bad = load_airframe(AIRFRAMES / "aerosonde.toml")
    bad.inertia.ClearField("jz")
    with pytest.raises(InvalidArgument) as caught:
        client.create_session("cascade", airframe=bad)
    assert [v.field for v in caught.value.field_violations] == ["airframe.inertia.jz"]
