"""The effective configuration is echoed back with every field set, and an
override changes exactly the field it names."""

import copy

import pytest
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import Message

from skyhold.v1 import config_pb2


def unset_fields(message: Message, path: str = "") -> list[str]:
    """Paths of every field that is not set, recursively.

    A field with presence must be present; an enum without presence must not
    be its *_UNSPECIFIED zero; a sensor channel marked `unbounded` needs no
    min/max; a deprecated (retired) field is never echoed.
    """
    missing = []
    descriptor = message.DESCRIPTOR
    unbounded = descriptor.name == "SensorChannelRange" and message.unbounded
    for fd in descriptor.fields:
        name = f"{path}.{fd.name}" if path else fd.name
        if fd.containing_oneof is not None and fd.containing_oneof.name == "kind":
            continue
        if unbounded and fd.name in ("min", "max"):
            continue
        if fd.GetOptions().deprecated:
            assert not message.HasField(fd.name), f"{name} is retired but echoed"
            continue
        if fd.type == FieldDescriptor.TYPE_MESSAGE and not fd.is_repeated:
            if not message.HasField(fd.name):
                missing.append(name)
            else:
                missing.extend(unset_fields(getattr(message, fd.name), name))
        elif fd.has_presence:
            if not message.HasField(fd.name):
                missing.append(name)
        elif fd.type == FieldDescriptor.TYPE_ENUM and getattr(message, fd.name) == 0:
            missing.append(f"{name} (unspecified)")
    return missing


CASES = [("composite", "default"), ("composite", "paper"), ("backstepping", "default"), ("cascade", "default")]


@pytest.mark.parametrize("kind, preset", CASES)
def test_every_config_field_is_echoed(sessions, kind, preset):
    session = sessions(kind, preset=preset)
    raw = session.info.raw
    assert session.kind == kind and raw.preset == preset
    assert raw.config.WhichOneof("kind") == kind
    assert unset_fields(getattr(raw.config, kind)) == []


def test_an_empty_preset_means_default(client, sessions):
    session = sessions("composite", preset="")
    assert session.info.preset == "default"
    assert session.info.config == sessions("composite", preset="default").info.config


def test_the_two_composite_presets_differ(sessions):
    assert sessions("composite", preset="paper").info.config != sessions("composite", preset="default").info.config


@pytest.mark.parametrize(
    "kind, override, path",
    [
        ("composite", {"tracking": {"ke1": {"roll": 5.5}}}, ("tracking", "ke1", "roll")),
        ("composite", {"fault": {"rate": {"yaw": 7.25}}}, ("fault", "rate", "yaw")),
        ("composite", {"fault": {"estimate_gyro_bias": False}}, ("fault", "estimate_gyro_bias")),
        ("backstepping", {"ke2": {"pitch": 11.5}}, ("ke2", "pitch")),
        ("cascade", {"roll": {"p": 0.0625}}, ("roll", "p")),
    ],
)
def test_an_override_changes_only_its_field(sessions, kind, override, path):
    default = sessions(kind).info.config
    changed = sessions(kind, config=override).info.config
    expected = copy.deepcopy(default)
    node, want = expected, override
    for key in path[:-1]:
        node, want = node[key], want[key]
    node[path[-1]] = want[path[-1]]
    assert changed == expected


def test_a_config_message_is_accepted_as_well_as_a_dict(sessions):
    message = config_pb2.CompositeConfig()
    # Within the gain rules (docs/controller.md, "Gains from bandwidths").
    message.tracking.ke2.pitch = 30.0
    session = sessions("composite", config=message)
    assert session.info.config["tracking"]["ke2"]["pitch"] == 30.0


def test_get_echoes_the_same_config(client, sessions):
    session = sessions("composite", config={"tracking": {"ke1": {"pitch": 4.5}}})
    assert client.session_info(session.session_id).raw.config == session.info.raw.config
