"""StepResult reads its fields from the response on first access; these check
that this is invisible: every field, its type, repr, copies and pickling."""

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from skyhold import convert
from skyhold.result import StepResult
from skyhold.v1 import control_service_pb2 as pb
from test_convert import _response

ARRAYS = {
    "command": (3,),
    "unsaturated_command": (3,),
    "attitude": (3,),
    "rates": (3,),
    "sensor_fault": (3,),
    "kinematic_disturbance": (3,),
    "dynamic_disturbance": (3,),
    "zeta1": (3,),
    "zeta2": (3,),
    "tracking_error": (3,),
    "effectiveness": (3, 3),
}


def test_every_field_reads_with_its_declared_type():
    result = StepResult.from_proto(_response())
    for f in dataclasses.fields(StepResult):
        value = getattr(result, f.name)
        if f.name in ARRAYS:
            assert isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == ARRAYS[f.name]
            assert not value.flags.writeable
        elif f.name == "raw":
            assert isinstance(value, pb.StepResponse)
    assert isinstance(result.saturated, tuple) and all(isinstance(x, bool) for x in result.saturated)
    assert isinstance(result.fault_observable, bool)
    assert isinstance(result.session_id, str)
    assert all(isinstance(getattr(result, n), int) for n in ("sequence", "step_index", "compute_time_ns"))


def test_a_field_is_read_once_and_kept():
    result = StepResult.from_proto(_response())
    assert result.command is result.command
    assert result.effectiveness is result.effectiveness


def test_matches_a_result_built_from_every_value():
    lazy = StepResult.from_proto(_response())
    eager = StepResult(**{f.name: getattr(StepResult.from_proto(_response()), f.name) for f in dataclasses.fields(StepResult)})
    for f in dataclasses.fields(StepResult):
        np.testing.assert_array_equal(getattr(lazy, f.name), getattr(eager, f.name))
    assert repr(lazy) == repr(eager)
    assert lazy == eager


def test_unknown_attributes_still_raise():
    result = StepResult.from_proto(_response())
    with pytest.raises(AttributeError):
        result.no_such_field
    with pytest.raises(AttributeError):
        result.command = np.zeros(3)


def test_copies_and_pickles_keep_every_field():
    result = StepResult.from_proto(_response())
    _ = result.command  # one field read, the others not yet
    for other in (copy.copy(result), copy.deepcopy(result), pickle.loads(pickle.dumps(result))):
        assert other == result
        np.testing.assert_array_equal(other.command, result.command)
        np.testing.assert_array_equal(other.effectiveness, result.effectiveness)
        assert other.saturated == result.saturated


def test_a_request_filled_inside_its_stream_message_equals_a_built_one():
    message = pb.StepStreamRequest()
    args = ("s", 4, 0.01, (1, 2, 3), np.array([4.0, 5.0, 6.0]), (7, 8, 9), 21.0, [0.1, 0.2, 0.3])
    convert.fill_step_request(message.step, *args)
    built = convert.step_request(*args[:5], gyro=args[5], airspeed=args[6], reference_rates=args[7])
    assert message.step == built
    assert message.step.HasField("gyro") and message.step.HasField("airspeed")


def test_a_bad_vector_leaves_the_message_untouched():
    request = pb.StepRequest()
    with pytest.raises(ValueError, match="gyro"):
        convert.fill_step_request(request, "s", 1, 0.01, (0, 0, 0), (0, 0, 0), (1, 2), None, None)
    assert request == pb.StepRequest()
