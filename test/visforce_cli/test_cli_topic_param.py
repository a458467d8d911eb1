"""`visforce topic` / `visforce param` (real processes) and the msgutil core (unit)."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from collections import OrderedDict

import numpy
import pytest
import yaml
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterType, ParameterValue
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header, String

from visforce_cli.param import (
    coerce_to_type,
    dump_yaml,
    format_get,
    parameters_to_dump,
    parse_parameter_value,
    resolve_node_name,
)
from visforce_cli.topic import CliError, RateWindow, choose_qos
from visforce_msgs.msg import ConstrainedGroundTruth, ImageFeatures, VisualForceControllerState
from visforce_runtime import msgutil
from visforce_runtime.testing import Collector

CLI = [sys.executable, "-m", "visforce_cli.cli"]
TALKER_BASE = [
    sys.executable,
    "-c",
    "from visforce_cli.demo_nodes import talker_main; talker_main()",
    "--ros-args",
]
TALKER = TALKER_BASE + ["-p", "rate_hz:=50.0"]


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def cli(ros, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return ros.run(CLI + list(args), timeout=timeout)


def cli_bg(ros, *args: str) -> subprocess.Popen:
    return ros.start(CLI + list(args), stderr=subprocess.PIPE)


def finish(proc: subprocess.Popen, timeout: float = 30.0) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def start_talker(ros, *extra: str, probe: str = "probe") -> subprocess.Popen:
    """Start the demo talker (50 Hz) and wait until its messages arrive in the test."""
    proc = ros.start(TALKER + list(extra))
    seen = Collector(ros.node(probe), String, "/chatter")
    assert seen.wait(1, 20.0), "talker did not start"
    return proc


def image_features(k: int = 0) -> ImageFeatures:
    msg = ImageFeatures(status=ImageFeatures.TRACKING, ids=[7, 8], u=[1.5, 2.5], v=[3.0, 4.0])
    msg.header.frame_id = "cam"
    msg.header.stamp.sec = k
    msg.quality = 0.75
    return msg


# --------------------------------------------------------------------------------------------
# unit: msgutil
# --------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_message_class_lookup_and_errors():
    assert msgutil.get_message_class("std_msgs/msg/String") is String
    assert msgutil.get_message_class("std_msgs/String") is String
    assert msgutil.get_message_class("visforce_msgs/msg/ImageFeatures") is ImageFeatures
    assert msgutil.message_type_name(ImageFeatures()) == "visforce_msgs/msg/ImageFeatures"
    with pytest.raises(msgutil.MessageTypeError, match=r"std_msgs/msg/Strin.*did you mean"):
        msgutil.get_message_class("std_msgs/msg/Strin")
    with pytest.raises(msgutil.MessageTypeError, match="no message package 'nopkg_msgs'"):
        msgutil.get_message_class("nopkg_msgs/msg/Foo")
    with pytest.raises(msgutil.MessageTypeError, match="invalid message type 'String'"):
        msgutil.get_message_class("String")
    with pytest.raises(msgutil.MessageTypeError, match="not messages"):
        msgutil.get_message_class("std_srvs/srv/Empty")


@pytest.mark.unit
def test_to_dict_and_yaml_like_ros2_topic_echo():
    d = msgutil.message_to_ordereddict(image_features(3))
    assert isinstance(d, OrderedDict)
    assert list(d) == msgutil.message_fields(ImageFeatures)
    assert d["header"] == {"stamp": {"sec": 3, "nanosec": 0}, "frame_id": "cam"}
    assert d["u"] == [1.5, 2.5] and type(d["u"]) is list
    expected = (
        "header:\n  stamp:\n    sec: 3\n    nanosec: 0\n  frame_id: cam\n"
        "status: 0\nreason: ''\nids:\n- 7\n- 8\nu:\n- 1.5\n- 2.5\nv:\n- 3.0\n- 4.0\n"
        "point_status: []\nquality: 0.75\nprocessing_time_s: 0.0\n---\n"
    )
    assert msgutil.format_echo(image_features(3)) == expected
    # fixed-size arrays come from rclpy as numpy arrays: rendered as plain lists
    gt = ConstrainedGroundTruth()
    gt.q = numpy.array([0.5, -1.0])
    plain = msgutil.message_to_ordereddict(gt)
    assert plain["q"] == [0.5, -1.0] and all(type(x) is float for x in plain["q"])
    assert "q:\n- 0.5\n- -1.0\n" in msgutil.message_to_yaml(gt)
    assert yaml.safe_load(msgutil.message_to_yaml(gt))["tip"] == {"x": 0.0, "y": 0.0, "z": 0.0}
    state = VisualForceControllerState()
    assert msgutil.message_to_ordereddict(state)["tau_saturated"] == [False, False]


@pytest.mark.unit
def test_truncation_no_arr_and_csv():
    msg = ImageFeatures(u=[float(i) for i in range(200)], reason="x" * 300)
    d = msgutil.message_to_ordereddict(msg, truncate_length=msgutil.DEFAULT_TRUNCATE_LENGTH)
    assert len(d["u"]) == 129 and d["u"][:3] == [0.0, 1.0, 2.0] and d["u"][-1] == "..."
    assert d["reason"] == "x" * 128 + "..."
    text = msgutil.format_echo(msg)  # the echo default truncates at 128
    assert "- 127.0\n- '...'\nv: []\n" in text and "- 128.0" not in text
    full = msgutil.format_echo(msg, truncate_length=None)
    assert "- 199.0\n" in full and "'...'" not in full
    abbreviated = msgutil.format_echo(msg, no_arr=True)
    assert "u: '<sequence type: double, length: 200>'" in abbreviated
    assert "q: '<array type: double[2]>'" in msgutil.format_echo(
        ConstrainedGroundTruth(), no_arr=True
    )
    small = image_features(1)
    assert msgutil.format_echo(small, csv=True) == "1,0,cam,0,,7,8,1.5,2.5,3.0,4.0,,0.75,0.0\n"
    assert msgutil.message_to_csv(msg, truncate_length=2).split(",")[6:9] == ["0.0", "1.0", "..."]
    assert msgutil.format_echo(small.u, csv=True) == "1.5,2.5\n"
    assert msgutil.format_echo(small.u) == "- 1.5\n- 2.5\n---\n"
    assert msgutil.format_echo("hello 3") == "hello 3\n---\n"


@pytest.mark.unit
def test_field_paths():
    msg = image_features(9)
    assert msgutil.parse_field_path("header.stamp.sec") == ["header", "stamp", "sec"]
    assert msgutil.parse_field_path("u[1]") == ["u", 1]
    assert msgutil.get_field(msg, "header.stamp.sec") == 9
    assert msgutil.get_field(msg, "u[1]") == 2.5
    assert msgutil.get_field(msg, "u[-1]") == 2.5
    assert msgutil.get_field(msg, "header").frame_id == "cam"
    assert msgutil.flatten_message(msg)[:3] == [
        ("header.stamp.sec", 9),
        ("header.stamp.nanosec", 0),
        ("header.frame_id", "cam"),
    ]
    assert ("u[1]", 2.5) in msgutil.flatten_message(msg)
    with pytest.raises(msgutil.FieldPathError) as err:
        msgutil.get_field(msg, "header.stam")
    assert "header.stam" in str(err.value) and "stamp, frame_id" in str(err.value)
    assert err.value.available == ["stamp", "frame_id"]
    with pytest.raises(msgutil.FieldPathError, match=r"index 5 out of range.*length 2"):
        msgutil.get_field(msg, "u[5]")
    with pytest.raises(msgutil.FieldPathError, match="bad segment"):
        msgutil.parse_field_path("u[x]")
    # static validation against the class, before any message arrives
    msgutil.validate_field_path(ImageFeatures, "header.stamp.nanosec")
    msgutil.validate_field_path(ImageFeatures, "u[3]")
    assert msgutil.validate_field_path(ImageFeatures, "header") is Header
    with pytest.raises(msgutil.FieldPathError, match="available fields: header, status"):
        msgutil.validate_field_path(ImageFeatures, "nope")
    with pytest.raises(msgutil.FieldPathError, match="not an array"):
        msgutil.validate_field_path(ImageFeatures, "quality[0]")
    with pytest.raises(msgutil.FieldPathError, match="fixed size 2"):
        msgutil.validate_field_path(ConstrainedGroundTruth, "q[2]")


@pytest.mark.unit
def test_dict_to_message_and_errors():
    values = yaml.safe_load("{header: {frame_id: cam, stamp: {sec: 4}}, u: [1, 2.5], status: 1}")
    msg = msgutil.dict_to_message("visforce_msgs/msg/ImageFeatures", values)
    assert msg.header.frame_id == "cam" and msg.header.stamp.sec == 4
    assert list(msg.u) == [1.0, 2.5] and msg.status == 1
    assert list(msgutil.dict_to_message(ConstrainedGroundTruth, {"q": [1, 2]}).q) == [1.0, 2.0]
    assert msgutil.dict_to_message(String, {"data": 42}).data == "42"
    assert msgutil.dict_to_message(String, None).data == ""
    stamp = msgutil.dict_to_message(ImageFeatures, {"header": "auto"}, now=lambda: Time(sec=11))
    assert stamp.header.stamp.sec == 11
    cases = [
        (String, {"dta": "x"}, r"unknown field 'dta'.*available fields: data"),
        (ImageFeatures, {"header": {"stap": 1}}, r"unknown field 'header.stap'.*stamp, frame_id"),
        (ImageFeatures, {"status": 300}, r"field 'status': 300 out of range for uint8"),
        (ImageFeatures, {"u": "x"}, r"field 'u': expected a list of double"),
        (ImageFeatures, {"u": [1.0, "a"]}, r"field 'u\[1\]': expected a number"),
        (ImageFeatures, {"header": 3}, r"field 'header': expected a mapping"),
        (ConstrainedGroundTruth, {"q": [1.0]}, r"field 'q': expected exactly 2 values, got 1"),
        (ConstrainedGroundTruth, {"in_contact": 1}, r"field 'in_contact': expected true or false"),
        (String, [1, 2], r"expected a mapping of field names"),
    ]
    for cls, bad, pattern in cases:
        with pytest.raises(msgutil.MessageFieldError, match=pattern):
            msgutil.dict_to_message(cls, bad)


# --------------------------------------------------------------------------------------------
# unit: pure parts of topic / param
# --------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_rate_window_and_qos_choice():
    window = RateWindow(window=100)
    assert window.stats() is None
    for k in range(51):
        window.add(k * 0.02 + (0.001 if k % 2 else 0.0))
    stats = window.stats()
    assert stats.window == 51 and abs(stats.rate - 50.0) < 0.1
    assert abs(stats.min_delta - 0.019) < 1e-9 and abs(stats.max_delta - 0.021) < 1e-9
    assert abs(stats.std_dev - 0.001) < 1e-9
    assert stats.format().startswith("average rate: 50.000\n\tmin: 0.019s max: 0.021s std dev:")
    assert stats.format().endswith("window: 51")
    assert choose_qos([("reliable", "volatile")]) == ("reliable", "volatile")
    assert choose_qos([("reliable", "volatile"), ("best_effort", "volatile")])[0] == "best_effort"
    assert choose_qos([("reliable", "transient_local")]) == ("reliable", "transient_local")
    assert choose_qos([]) == ("best_effort", "volatile")
    assert choose_qos([("best_effort", "volatile")], reliability="reliable")[0] == "reliable"


@pytest.mark.unit
def test_parameter_values_and_dump():
    P = ParameterType
    assert parse_parameter_value("20.0").type == P.PARAMETER_DOUBLE
    assert parse_parameter_value("20").integer_value == 20
    assert parse_parameter_value("true").bool_value is True
    assert parse_parameter_value("hello world").string_value == "hello world"
    assert parse_parameter_value("").type == P.PARAMETER_STRING
    assert parse_parameter_value("").string_value == ""
    assert list(parse_parameter_value("[1, 2]").integer_array_value) == [1, 2]
    assert list(parse_parameter_value("[1, 2.5]").double_array_value) == [1.0, 2.5]
    assert list(parse_parameter_value("[a, b]").string_array_value) == ["a", "b"]
    assert parse_parameter_value("[1, a]").string_value == "[1, a]"
    as_double = coerce_to_type(parse_parameter_value("20"), P.PARAMETER_DOUBLE, "20")
    assert as_double.type == P.PARAMETER_DOUBLE and as_double.double_value == 20.0
    as_text = coerce_to_type(parse_parameter_value("42"), P.PARAMETER_STRING, "42")
    assert as_text.string_value == "42"
    assert format_get(ParameterValue(type=P.PARAMETER_STRING, string_value="hi")) == (
        "String value is: hi"
    )
    assert format_get(ParameterValue(type=P.PARAMETER_DOUBLE, double_value=20.0)) == (
        "Double value is: 20.0"
    )
    assert resolve_node_name("talker") == "/talker" == resolve_node_name("/talker/")
    assert resolve_node_name("ns/cam") == "/ns/cam"
    with pytest.raises(CliError, match="invalid node name"):
        resolve_node_name("bad name")
    params = {"rate_hz": 20.0, "qos.depth": 5, "qos.reliable": True, "message": "hi"}
    tree = parameters_to_dump("/ns/talker", params)
    assert tree == {
        "/ns/talker": {
            "ros__parameters": {
                "message": "hi",
                "qos": {"depth": 5, "reliable": True},
                "rate_hz": 20.0,
            }
        }
    }
    assert yaml.safe_load(dump_yaml("/ns/talker", params)) == tree


# --------------------------------------------------------------------------------------------
# node: the CLI against real processes
# --------------------------------------------------------------------------------------------


@pytest.mark.node
@pytest.mark.timeout(60)
def test_topic_list_info_echo_hz(ros):
    start_talker(ros)
    hz = cli_bg(ros, "topic", "hz", "/chatter", "--duration", "3")
    listed = cli(ros, "topic", "list", "-t", "--spin-time", "8")
    info = cli(ros, "topic", "info", "/chatter", "--spin-time", "8")
    echo = cli(ros, "topic", "echo", "/chatter", "--once")

    assert listed.returncode == 0, listed.stderr
    assert "/chatter [std_msgs/msg/String]" in listed.stdout.splitlines()
    assert info.returncode == 0, info.stderr
    assert "Type: std_msgs/msg/String" in info.stdout
    assert "Publisher count: 1" in info.stdout
    assert echo.returncode == 0, echo.stderr
    assert echo.stdout.endswith("---\n")
    doc = yaml.safe_load(echo.stdout.split("---")[0])
    assert re.fullmatch(r"hello \d+", doc["data"]), echo.stdout

    code, out, err = finish(hz)
    assert code == 0, err
    rates = [float(r) for r in re.findall(r"average rate: ([0-9.]+)", out)]
    assert rates, out
    assert "\tmin: " in out and "window: " in out
    assert 40.0 <= rates[-1] <= 60.0, out


@pytest.mark.node
@pytest.mark.timeout(60)
def test_hz_duration_counts_from_the_first_message(ros):
    """`--duration` is the measuring window after the first message; a silent topic is an
    error after `--timeout`, naming the topic."""
    silent = cli(
        ros, "topic", "hz", "/nobody", "std_msgs/msg/String", "--duration", "1", "--timeout", "1.5"
    )
    assert silent.returncode == 1
    assert "no message received on '/nobody' in 1.5 s" in silent.stderr, silent.stderr
    hz = cli_bg(ros, "topic", "hz", "/chatter", "--duration", "2", "--timeout", "30")
    time.sleep(3.0)  # the talker starts only now: the window waits for its first message
    start_talker(ros)
    code, out, err = finish(hz)
    assert code == 0, err
    rates = [float(r) for r in re.findall(r"average rate: ([0-9.]+)", out)]
    assert rates and 40.0 <= rates[-1] <= 60.0, out


@pytest.mark.node
@pytest.mark.timeout(60)
def test_param_get_set_dump(ros, tmp_path):
    talker = start_talker(ros)
    unknown = cli_bg(ros, "param", "get", "/no_such_node", "rate_hz", "--timeout", "4")

    ok = cli(ros, "param", "set", "/talker", "rate_hz", "20.0")
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.strip() == "Set parameter successful"
    got = cli(ros, "param", "get", "talker", "rate_hz")
    assert got.returncode == 0 and got.stdout.strip() == "Double value is: 20.0", got

    too_fast = cli(ros, "param", "set", "/talker", "rate_hz", "5000.0")
    assert too_fast.returncode != 0
    reason = (too_fast.stdout + too_fast.stderr).strip()
    assert reason.startswith("Setting parameter failed: ") and "1000" in reason, reason
    empty = cli(ros, "param", "set", "/talker", "message", "")
    assert empty.returncode != 0
    assert "Setting parameter failed: message must not be empty" in empty.stdout + empty.stderr

    dump = cli(ros, "param", "dump", "/talker")
    assert dump.returncode == 0, dump.stderr
    params = yaml.safe_load(dump.stdout)["/talker"]["ros__parameters"]
    assert params["rate_hz"] == 20.0 and params["message"] == "hello"

    code, _, err = finish(unknown)
    assert code == 1 and "node '/no_such_node' not found" in err and "/talker" in err, err

    # the dump loads back with --params-file
    (tmp_path / "talker.yaml").write_text(dump.stdout.replace("message: hello", "message: back"))
    ros.stop(talker)
    ros.start(TALKER_BASE + ["--params-file", str(tmp_path / "talker.yaml")])
    again = cli(ros, "param", "get", "/talker", "message", "--timeout", "10")
    assert again.stdout.strip() == "String value is: back", again
    rate = cli(ros, "param", "get", "/talker", "rate_hz")
    assert rate.stdout.strip() == "Double value is: 20.0", rate


@pytest.mark.node
@pytest.mark.timeout(60)
def test_echo_custom_type_fields_csv_qos_and_errors(ros):
    node = ros.node("features_pub")
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = node.create_publisher(ImageFeatures, "/features", best_effort)
    node.create_timer(0.05, lambda: pub.publish(image_features(5)))
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    node.create_publisher(String, "/latched", latched).publish(String(data="latched once"))

    field = cli_bg(ros, "topic", "echo", "/features", "--once", "--field", "u")
    csv = cli_bg(ros, "topic", "echo", "/features", "--once", "--csv")
    field_csv = cli_bg(ros, "topic", "echo", "/features", "--once", "--field", "u", "--csv")
    index = cli_bg(ros, "topic", "echo", "/features", "--once", "--field", "header.stamp.sec")
    late = cli_bg(ros, "topic", "echo", "/latched", "--once", "--timeout", "10")
    missing = cli_bg(ros, "topic", "echo", "/does_not_exist", "--timeout", "1")
    bad_type = cli_bg(ros, "topic", "echo", "/features", "nopkg_msgs/msg/Nope", "--once")
    bad_field = cli_bg(ros, "topic", "echo", "/features", "--once", "--field", "header.stam")

    code, out, err = finish(field)
    assert code == 0, err
    assert out == "- 1.5\n- 2.5\n---\n"
    code, out, err = finish(csv)
    assert code == 0 and out == "5,0,cam,0,,7,8,1.5,2.5,3.0,4.0,,0.75,0.0\n", (out, err)
    code, out, err = finish(field_csv)
    assert code == 0 and out == "1.5,2.5\n", (out, err)
    code, out, err = finish(index)
    assert code == 0 and out == "5\n---\n", (out, err)
    code, out, err = finish(late)
    assert code == 0 and out == "data: latched once\n---\n", (out, err)

    code, out, err = finish(missing)
    assert code == 1 and "'/does_not_exist' not found" in err, err
    code, out, err = finish(bad_type)
    assert code == 1 and "nopkg_msgs/msg/Nope" in err, err
    code, out, err = finish(bad_field)
    assert code == 1 and "header.stam" in err and "stamp, frame_id" in err, err


@pytest.mark.node
@pytest.mark.timeout(60)
def test_topic_pub(ros):
    got = Collector(ros.node("pub_sink"), String, "/cmd")
    bad = cli_bg(ros, "topic", "pub", "/cmd", "std_msgs/msg/String", "{dta: hi}", "--once")
    done = cli(ros, "topic", "pub", "/cmd", "std_msgs/msg/String", "{data: hi}", "--once")
    assert done.returncode == 0, done.stderr
    assert [m.data for m in got.wait(1, 10.0)] == ["hi"]
    code, _, err = finish(bad)
    assert code == 1 and "unknown field 'dta'" in err and "available fields: data" in err, err


@pytest.mark.node
@pytest.mark.timeout(30)
def test_integer_given_for_a_float_parameter_is_taken_as_float(ros) -> None:
    from rclpy.parameter import Parameter

    from visforce_runtime.params import P, declare

    node = ros.node(
        "coerce_test",
        parameter_overrides=[
            Parameter("duration_s", Parameter.Type.INTEGER, 6),
            Parameter("gains", Parameter.Type.INTEGER_ARRAY, [20, 4]),
            Parameter("count", Parameter.Type.INTEGER, 3),
        ],
    )
    values = declare(
        node,
        [
            P("duration_s", 1.0, "a float", 0.0, 100.0),
            P("gains", [1.0, 1.0], "a float array", 0.0, 100.0, length=2),
            P("count", 1, "an integer", 0, 10),
        ],
    )
    assert values == {"duration_s": 6.0, "gains": [20.0, 4.0], "count": 3}
    assert isinstance(values["duration_s"], float) and isinstance(values["count"], int)
    assert node.get_parameter("duration_s").type_ == Parameter.Type.DOUBLE
    from rclpy.exceptions import InvalidParameterValueException

    with pytest.raises(InvalidParameterValueException, match="duration_s"):  # range still holds
        declare(
            ros.node(
                "coerce_range_test",
                parameter_overrides=[Parameter("duration_s", Parameter.Type.INTEGER, 500)],
            ),
            [P("duration_s", 1.0, "a float", 0.0, 100.0)],
        )
