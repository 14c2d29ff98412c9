import math

import numpy as np
import pytest

from skyhold import attitude_deg, deg, rad


def test_deg_turns_degrees_into_radians():
    assert deg(180) == math.pi
    assert deg(-90.0) == -math.pi / 2
    np.testing.assert_allclose(deg([0, 90, 180]), [0, math.pi / 2, math.pi])
    assert isinstance(deg(np.array([1.0, 2.0])), np.ndarray)


def test_rad_turns_radians_into_degrees():
    assert rad(math.pi) == 180.0
    np.testing.assert_allclose(rad(np.array([math.pi / 4, -math.pi])), [45.0, -180.0])


def test_round_trip_is_exact_enough():
    values = np.linspace(-720, 720, 97)
    np.testing.assert_allclose(rad(deg(values)), values, rtol=0, atol=1e-12)


def test_attitude_deg_takes_three_numbers_or_one_sequence():
    np.testing.assert_allclose(attitude_deg(20, 5, -10), np.radians([20, 5, -10]))
    np.testing.assert_allclose(attitude_deg((20, 5, -10)), np.radians([20, 5, -10]))
    assert attitude_deg(1, 2, 3).shape == (3,)


@pytest.mark.parametrize("args", [((1, 2),), ((1, 2, 3, 4),), (1, 2)])
def test_attitude_deg_rejects_wrong_shapes(args):
    with pytest.raises(ValueError):
        attitude_deg(*args)
