"""visforce_runtime.cdr against rclpy's serialize_message, on random messages of many types."""

from __future__ import annotations

import random

import numpy as np
import pytest
from msg_samples import ALL, random_msg
from rclpy.serialization import deserialize_message, serialize_message

from visforce_runtime import cdr

pytestmark = pytest.mark.unit

# every type the paper-1 station publishes from Python (what intra.py encodes for the recorder)
GRAPH = (
    "sensor_msgs/JointState",
    "sensor_msgs/CameraInfo",
    "sensor_msgs/Image",
    "geometry_msgs/WrenchStamped",
    "rosgraph_msgs/Clock",
    "std_msgs/Bool",
    "visforce_msgs/ConstrainedGroundTruth",
    "visforce_msgs/VisualForceTrajectory",
    "visforce_msgs/VisualForceControllerState",
    "visforce_msgs/JointEffortCommand",
    "visforce_msgs/ImageFeatures",
    "visforce_msgs/VisualServoState",
)


def test_the_graph_types_are_all_covered():
    names = {f"{c.__module__.split('.')[0]}/{c.__name__}" for c in ALL if cdr.encoder(c)}
    missing = [t for t in GRAPH if t not in names]
    assert not missing, f"no encoder for {missing}"
    assert len(names) > 0.9 * len(ALL)  # nearly everything of the common packages too


@pytest.mark.parametrize("cls", ALL, ids=lambda c: f"{c.__module__.split('.')[0]}/{c.__name__}")
def test_random_messages_decode_as_serialize_messages_do(cls):
    enc = cdr.encoder(cls)
    if enc is None:
        pytest.skip("not covered (serialize falls back to serialize_message)")
    rng = random.Random(hash(cls.__name__) & 0xFFFF)
    for i in range(12):
        msg = cls() if i == 0 else random_msg(cls, rng)  # defaults first: empty everything
        ours, theirs = enc(msg), serialize_message(msg)
        assert ours[:4] == b"\x00\x01\x00\x00"
        assert len(ours) <= len(theirs)  # rmw's length can include reserved, unused bytes
        back = deserialize_message(ours, cls)
        assert back == deserialize_message(theirs, cls) == msg, enc.source
        # and the bytes equal rmw's but where rmw leaves padding uninitialised (ours: zeros)
        differ = [i for i, (a, b) in enumerate(zip(ours, theirs, strict=False)) if a != b]
        assert all(ours[i] == 0 for i in differ), (differ, enc.source)


def test_a_value_it_cannot_pack_is_a_value_error_naming_the_type():
    from visforce_msgs.msg import ConstrainedGroundTruth, JointEffortCommand

    m = ConstrainedGroundTruth()
    m._q = np.zeros(3)  # past the setter: a wrong fixed-array size (rclpy aborts on it)
    with pytest.raises(ValueError, match="ConstrainedGroundTruth.*array of 2"):
        cdr.serialize(m)
    m = ConstrainedGroundTruth(normal_force=1.0)
    m._normal_force = "not a number"  # rclpy: TypeError
    with pytest.raises(ValueError, match="visforce_msgs/ConstrainedGroundTruth"):
        cdr.serialize(m)
    m = JointEffortCommand(name=["a"], effort=[1.0])
    m._header._stamp._nanosec = 2**32  # rclpy: ValueError
    with pytest.raises(ValueError, match="JointEffortCommand"):
        cdr.serialize(m)


def test_an_uncovered_type_uses_serialize_message(monkeypatch):
    from std_msgs.msg import String

    monkeypatch.setitem(cdr._ENCODERS, String, None)
    assert cdr.serialize(String(data="x")) == serialize_message(String(data="x"))


def test_a_bounded_sequence_over_its_bound_is_refused():
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

    m = ParameterDescriptor(name="gain")
    m._floating_point_range = [FloatingPointRange(), FloatingPointRange()]  # bound: 1
    with pytest.raises(ValueError, match="ParameterDescriptor.*bound 1"):
        cdr.serialize(m)
    m._floating_point_range = [FloatingPointRange(from_value=0.0, to_value=2.0)]
    back = deserialize_message(cdr.serialize(m), ParameterDescriptor)
    assert back == m


def test_images_keep_their_bytes():
    from sensor_msgs.msg import Image

    img = Image(height=2, width=3, encoding="rgb8", step=9)
    img.data = bytes(range(18))
    back = deserialize_message(cdr.serialize(img), Image)
    assert bytes(back.data) == bytes(range(18)) and back.encoding == "rgb8"
