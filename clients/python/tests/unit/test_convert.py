import math

import numpy as np
import pytest

from skyhold import SessionInfo, StepResult
from skyhold import convert
from skyhold.v1 import config_pb2, control_service_pb2 as pb, types_pb2


@pytest.mark.parametrize("value", [(0.1, -0.2, 3.0), [0.1, -0.2, 3.0], np.array([0.1, -0.2, 3.0]), np.array([0.1, -0.2, 3.0], dtype=np.float32)])
def test_step_request_takes_tuples_lists_and_arrays(value):
    request = convert.step_request("s", 7, 0.01, value, value)
    assert request.attitude.roll == float(np.float64(value[0]))
    assert request.reference.yaw == 3.0
    assert request.sequence == 7 and request.session_id == "s" and request.dt == 0.01


def test_optional_inputs_are_unset_unless_given():
    request = convert.step_request("s", 1, 0.01, (0, 0, 0), (0, 0, 0))
    assert not request.HasField("gyro")
    assert not request.HasField("airspeed")
    assert not request.HasField("reference_rates")
    request = convert.step_request("s", 1, 0.01, (0, 0, 0), (0, 0, 0), gyro=(1, 2, 3), airspeed=0.0, reference_rates=(4, 5, 6))
    assert (request.gyro.p, request.gyro.q, request.gyro.r) == (1.0, 2.0, 3.0)
    assert request.HasField("airspeed") and request.airspeed == 0.0
    assert request.reference_rates.yaw == 6.0


def test_nan_is_passed_through_for_the_server_to_judge():
    request = convert.step_request("s", 1, 0.01, (math.nan, 0, 0), (0, 0, 0))
    assert math.isnan(request.attitude.roll)


def test_messages_are_taken_as_they_are():
    att = types_pb2.Attitude(roll=1, pitch=2, yaw=3)
    rates = types_pb2.BodyRates(p=4, q=5, r=6)
    request = convert.step_request("s", 1, 0.01, att, att, gyro=rates)
    assert request.attitude == att and request.gyro == rates


@pytest.mark.parametrize("bad", [(1, 2), (1, 2, 3, 4), np.zeros(4)])
def test_wrong_lengths_cannot_be_sent(bad):
    with pytest.raises(ValueError, match="attitude must be 3 numbers"):
        convert.step_request("s", 1, 0.01, bad, (0, 0, 0))


def test_a_scalar_is_not_a_vector():
    with pytest.raises(TypeError, match="gyro"):
        convert.step_request("s", 1, 0.01, (0, 0, 0), (0, 0, 0), gyro=1.0)


def test_config_dict_uses_proto_field_names():
    message = convert.controller_config("composite", {"tracking": {"ke1": {"roll": 5.0}}, "fault": {"rate": {"yaw": 9}}})
    assert message.WhichOneof("kind") == "composite"
    assert message.composite.tracking.ke1.roll == 5.0
    assert message.composite.tracking.ke1.HasField("roll")
    assert not message.composite.tracking.ke1.HasField("pitch")
    assert message.composite.fault.rate.yaw == 9.0


def test_config_dict_may_name_its_kind_and_enums_by_name():
    message = convert.controller_config("composite", {"composite": {"kinematics": {"mode": "KINEMATICS_MODE_EULER"}}})
    assert message.composite.kinematics.mode == config_pb2.KINEMATICS_MODE_EULER
    cascade = convert.controller_config("cascade", {"roll": {"p": 0.1}})
    assert cascade.WhichOneof("kind") == "cascade" and cascade.cascade.roll.p == 0.1


def test_unknown_config_fields_are_refused():
    with pytest.raises(ValueError, match="trackin"):
        convert.controller_config("composite", {"trackin": {"ke1": {"roll": 5.0}}})


def test_config_messages_are_wrapped():
    inner = config_pb2.BacksteppingConfig(trim_airspeed=20.0)
    message = convert.controller_config("backstepping", inner)
    assert message.backstepping.trim_airspeed == 20.0
    whole = config_pb2.ControllerConfig()
    assert convert.controller_config("composite", whole) is whole
    assert convert.controller_config("composite", None) is None


def test_kinds():
    assert convert.kind_value("Composite") == pb.CONTROLLER_KIND_COMPOSITE
    assert convert.kind_name(pb.CONTROLLER_KIND_CASCADE) == "cascade"
    assert convert.kind_value("indi") == pb.CONTROLLER_KIND_INDI
    assert convert.kind_name(pb.CONTROLLER_KIND_INDI) == "indi"
    with pytest.raises(ValueError, match="kind"):
        convert.kind_value("pid")


def _response(**overrides):
    response = pb.StepResponse(
        session_id="s",
        sequence=3,
        step_index=2,
        command=types_pb2.Surfaces(aileron=0.1, elevator=-0.2, rudder=0.3),
        unsaturated_command=types_pb2.Surfaces(aileron=0.5, elevator=-0.2, rudder=0.3),
        saturated=types_pb2.SurfaceFlags(aileron=True),
        fault_observable=True,
        tracking_error=types_pb2.Attitude(roll=0.01, pitch=0.02, yaw=-0.03),
        compute_time_ns=1234,
    )
    e = response.estimates
    e.attitude.roll, e.rates.q, e.sensor_fault.yaw = 1.0, 2.0, 3.0
    e.kinematic_disturbance.pitch, e.dynamic_disturbance.r = 4.0, 5.0
    e.auxiliary.zeta1.roll, e.auxiliary.zeta2.p = 6.0, 7.0
    e.effectiveness.p.aileron, e.effectiveness.q.elevator, e.effectiveness.r.aileron = 10.0, 20.0, 13.0
    for key, value in overrides.items():
        setattr(response, key, value)
    return response


def test_step_result_unpacks_every_field():
    result = StepResult.from_proto(_response())
    np.testing.assert_array_equal(result.command, [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(result.unsaturated_command, [0.5, -0.2, 0.3])
    assert result.saturated == (True, False, False)
    assert result.attitude[0] == 1.0 and result.rates[1] == 2.0 and result.sensor_fault[2] == 3.0
    assert result.kinematic_disturbance[1] == 4.0 and result.dynamic_disturbance[2] == 5.0
    assert result.zeta1[0] == 6.0 and result.zeta2[0] == 7.0
    assert result.effectiveness.shape == (3, 3)
    assert result.effectiveness[0, 0] == 10.0 and result.effectiveness[1, 1] == 20.0 and result.effectiveness[2, 0] == 13.0
    assert result.fault_observable is True
    np.testing.assert_array_equal(result.tracking_error, [0.01, 0.02, -0.03])
    assert (result.session_id, result.sequence, result.step_index, result.compute_time_ns) == ("s", 3, 2, 1234)
    assert result.raw.sequence == 3


def test_step_result_is_frozen_and_read_only():
    result = StepResult.from_proto(_response())
    with pytest.raises(AttributeError):
        result.step_index = 9
    with pytest.raises(ValueError):
        result.command[0] = 1.0


def test_step_results_compare_without_compute_time():
    assert StepResult.from_proto(_response()) == StepResult.from_proto(_response(compute_time_ns=99))
    assert StepResult.from_proto(_response()) != StepResult.from_proto(_response(step_index=5))


def test_session_info_gives_the_config_as_a_dict():
    raw = pb.SessionInfo(session_id="a", kind=pb.CONTROLLER_KIND_COMPOSITE, preset="paper", step_count=4, last_sequence=9)
    raw.config.composite.tracking.ke1.roll = 5.5
    info = SessionInfo.from_proto(raw)
    assert (info.session_id, info.kind, info.preset, info.step_count, info.last_sequence) == ("a", "composite", "paper", 4, 9)
    assert info.config == {"tracking": {"ke1": {"roll": 5.5}}}


def test_non_finite_and_numpy_config_values_reach_the_message():
    message = convert.controller_config(
        "composite", {"tracking": {"ke1": {"roll": math.nan, "pitch": -math.inf, "yaw": np.float64(2.5)}}}
    )
    ke1 = message.composite.tracking.ke1
    assert math.isnan(ke1.roll) and ke1.pitch == -math.inf and ke1.yaw == 2.5
