"""Bags without ROS nodes: writer, readers (ours, rosbags, mcap_ros2), metadata v9, split,
compression, truncation and repair, info, reports and the report registry (issue 5)."""

from __future__ import annotations

import array
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64, String

from visforce_cli import bag as bag_cli
from visforce_cli import bagio, report
from visforce_msgs.msg import ConstrainedGroundTruth, ImageFeatures
from visforce_runtime import msgutil

STORE = get_typestore(Stores.ROS2_JAZZY)
for _name in ("visforce_msgs/msg/ImageFeatures", "visforce_msgs/msg/ConstrainedGroundTruth"):
    STORE.register(get_types_from_msg(bagio.interface_file(_name).read_text(), _name))
T0 = 1_700_000_000_000_000_000  # [ns] bag log-time origin
BEST_EFFORT = bagio.qos_dict(reliability="best_effort", depth=5)
LATCHED = bagio.qos_dict(durability="transient_local", depth=1)


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def make_messages() -> list[tuple[str, object, int]]:
    """(topic, message, log_time) for every stream the round trip must cover."""
    out: list[tuple[str, object, int]] = []
    rng = np.random.default_rng(5)
    for i in range(1000):  # 1 kHz for 1 s
        t = T0 + i * 1_000_000
        w = WrenchStamped()
        w.header.stamp = stamp(t - 200_000)
        w.header.frame_id = "jr3"
        w.wrench.force.x, w.wrench.force.z = float(i), float(np.sin(i / 50.0))
        w.wrench.torque.y = -0.5 * i
        out.append(("/jr3/wrench", w, t))
        out.append(("/clock", Clock(clock=stamp(t)), t))
        js = JointState(name=["q1", "q2"], position=[0.01 * i, -0.02 * i], velocity=[1.0, 2.0])
        js.header.stamp = stamp(t)
        out.append(("/joint_states", js, t + 1))
    for i in range(3):  # 640x480 rgb8 frames
        t = T0 + i * 33_333_333
        img = Image(height=480, width=640, encoding="rgb8", step=640 * 3)
        img.header.stamp = stamp(t)
        img.data = array.array("B", rng.integers(0, 256, 640 * 480 * 3, dtype=np.uint8).tobytes())
        out.append(("/camera/image_raw", img, t + 2))
        f = ImageFeatures(ids=[7], u=[230.5 + i], v=[136.25], quality=0.9, reason="")
        f.header.stamp = stamp(t)
        out.append(("/tracker/features", f, t + 3))
        gt = ConstrainedGroundTruth(in_contact=bool(i % 2), normal_force=5.0 + i)
        gt.q = [0.1 * i, 0.2]
        gt.tip.x = 0.25
        out.append(("/sim/ground_truth", gt, t + 4))
    out.append(("/latched", String(data="latched value"), T0))
    out.sort(key=lambda m: m[2])
    return out


_DATA: dict[int, bytes] = {}


def data_of(msg: object) -> bytes:
    """The CDR bytes of ``msg`` as DDS would carry them, serialized once.

    ``rclpy.serialization.serialize_message`` returns its buffer rounded up with up to 7
    uninitialised bytes (DDS payloads are exact): two serializations may differ there, and
    rosbags rejects more than 3 trailing bytes. Cut at the end rosbags' decoder finds."""
    key = id(msg)
    if key not in _DATA:
        raw = serialize_message(msg)
        typename = msgutil.message_type_name(msg)
        msgdef = STORE.get_msgdef(typename)
        _, end = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, STORE)
        _DATA[key] = raw[: 4 + end]
        _KEEP.append(msg)
    return _DATA[key]


_KEEP: list[object] = []  # keeps ids unique while their bytes are cached


QOS = {"/camera/image_raw": [BEST_EFFORT], "/latched": [LATCHED]}


def write_bag(path: Path, messages, **kwargs) -> dict[str, int]:
    ids: dict[str, int] = {}
    with bagio.BagWriter(path, **kwargs) as w:
        for topic, msg, t in messages:
            if topic not in ids:
                ids[topic] = w.add_topic(
                    topic,
                    msgutil.message_type_name(msg),
                    offered_qos_profiles=QOS.get(topic, [bagio.qos_dict()]),
                )
            w.write(ids[topic], t, data_of(msg))
    return ids


def assert_same_fields(ros_msg, other, where: str = "") -> None:
    """Every field of a rclpy message equals the attribute of the same name in ``other``
    (a rosbags or mcap_ros2 decoded object)."""
    for name in msgutil.message_fields(ros_msg):
        a, b = getattr(ros_msg, name), getattr(other, name)
        path = f"{where}.{name}"
        if msgutil.is_message(a):
            assert_same_fields(a, b, path)
        elif isinstance(a, (list, tuple, array.array, np.ndarray)):
            assert len(a) == len(b), path
            if len(a) and msgutil.is_message(a[0]):
                for i, (x, y) in enumerate(zip(a, b, strict=True)):
                    assert_same_fields(x, y, f"{path}[{i}]")
            else:
                assert list(a) == list(b), path
        else:
            assert a == b, path


# --------------------------------------------------------------------------------------------
# definitions and QoS
# --------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_message_definition_embeds_nested_types_once() -> None:
    from mcap_ros2._dynamic import generate_dynamic

    text = bagio.message_definition("visforce_msgs/msg/ConstrainedGroundTruth")
    assert text.startswith("# Simulator ground truth")
    for dep in ("std_msgs/Header", "geometry_msgs/Point", "builtin_interfaces/Time"):
        assert text.count(f"{'=' * 80}\nMSG: {dep}\n") == 1, dep
    generate_dynamic("visforce_msgs/msg/ConstrainedGroundTruth", text)  # parses
    image = bagio.message_definition("sensor_msgs/Image")
    assert image.count("MSG: ") == 2  # Header, Time
    assert bagio.type_description_hash("sensor_msgs/msg/Image").startswith("RIHS01_")
    with pytest.raises(bagio.BagError, match="no_such_pkg"):
        bagio.message_definition("no_such_pkg/msg/X")
    with pytest.raises(bagio.BagError, match="invalid message type"):
        bagio.message_definition("not a type")


@pytest.mark.unit
def test_qos_choices_and_helpers() -> None:
    rel, be = bagio.qos_dict(), bagio.qos_dict(reliability="best_effort")
    assert bagio.recording_qos([rel, be]) == ("best_effort", "volatile")
    assert bagio.recording_qos([LATCHED, LATCHED]) == ("reliable", "transient_local")
    assert bagio.recording_qos([LATCHED, rel]) == ("reliable", "volatile")
    assert bagio.playback_qos([LATCHED])["durability"] == "transient_local"
    assert bagio.playback_qos([bagio.qos_dict(depth=0)])["depth"] == 5000  # unknown depth
    text = bagio.qos_profiles_to_yaml([be])
    assert bagio.qos_profiles_from_yaml(text) == [be]
    assert bagio.qos_dict(deadline_ns=bagio.INFINITE_NS)["deadline"] == {
        "sec": 9223372036,
        "nsec": 854775807,
    }
    assert bagio.parse_remaps(["/a:=/b", "c:=d"]) == {"/a": "/b", "/c": "/d"}
    with pytest.raises(bagio.BagError, match="invalid remap 'oops'"):
        bagio.parse_remaps(["oops"])
    tl = bagio.PlaybackTimeline(first_ns=T0, rate=2.0, wall_start=10.0)
    assert tl.wall_time(T0 + 1_000_000_000) == pytest.approx(10.5)
    assert tl.bag_time(10.5) == T0 + 1_000_000_000
    with pytest.raises(bagio.BagError, match="rate"):
        bagio.PlaybackTimeline(T0, 0.0, 0.0)


# --------------------------------------------------------------------------------------------
# round trip through three readers
# --------------------------------------------------------------------------------------------


@pytest.mark.unit
@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
def test_round_trip_bytes_rosbags_and_mcap_ros2(tmp_path: Path, compression: str) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    messages = make_messages()
    bag_dir = tmp_path / "bag"
    write_bag(bag_dir, messages, compression=compression)

    # ours: same bytes, same order (log time, ties in write order)
    bag = bagio.open_bag(bag_dir)
    assert not bag.truncated_files
    got = [(m.topic, m.data, m.log_time) for m in bag.messages()]
    assert got == [(t, data_of(m), lt) for t, m, lt in messages]

    # rosbags AnyReader: every field equal, QoS and counts from the bag
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag_dir], default_typestore=store) as reader:
        assert reader.message_count == len(messages)
        decoded = [
            (c.topic, reader.deserialize(raw, c.msgtype), t) for c, t, raw in reader.messages()
        ]
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert [(t, lt) for t, _, lt in decoded] == [(t, lt) for t, _, lt in messages]
    for (topic, ros_msg, _), (_, other, _) in zip(messages, decoded, strict=True):
        assert_same_fields(ros_msg, other, topic)
    assert qos["/camera/image_raw"][0].reliability.name == "BEST_EFFORT"
    assert qos["/latched"][0].durability.name == "TRANSIENT_LOCAL"

    # mcap_ros2: decodes with the embedded definitions only
    with open(bag_dir / "bag_0.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        via_mcap = list(reader.iter_decoded_messages())
    assert len(via_mcap) == len(messages)
    for (topic, ros_msg, lt), (schema, channel, message, decoded_msg) in zip(
        messages, via_mcap, strict=True
    ):
        assert channel.topic == topic and message.log_time == lt
        assert schema.encoding == "ros2msg"
        assert schema.name == msgutil.message_type_name(ros_msg)
        assert_same_fields(ros_msg, decoded_msg, topic)


@pytest.mark.unit
def test_metadata_yaml_is_rosbag2_v9(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    messages = make_messages()
    write_bag(tmp_path / "bag", messages)
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["message_count"] == len(messages)
    times = [lt for _, _, lt in messages]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    assert info["files"][0]["path"] == "bag_0.mcap"
    assert info["files"][0]["message_count"] == len(messages)
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/jr3/wrench"]["message_count"] == 1000
    meta = topics["/camera/image_raw"]["topic_metadata"]
    assert meta["type"] == "sensor_msgs/msg/Image"
    assert meta["serialization_format"] == "cdr"
    assert meta["type_description_hash"].startswith("RIHS01_")
    qos = meta["offered_qos_profiles"][0]
    assert set(qos) == {
        "history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
        "liveliness_lease_duration", "avoid_ros_namespace_conventions",
    }  # fmt: skip
    assert qos["reliability"] == "best_effort"
    with Reader(tmp_path / "bag") as reader:  # rosbags' own rosbag2 reader
        assert reader.message_count == len(messages)
        assert {c.topic: c.msgcount for c in reader.connections}["/clock"] == 1000


@pytest.mark.unit
def test_split_by_size_keeps_order_and_metadata(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    messages = make_messages()
    write_bag(tmp_path / "bag", messages, max_bag_size=1_000_000, chunk_size=100_000)
    files = sorted(p.name for p in (tmp_path / "bag").glob("*.mcap"))
    assert len(files) >= 3  # three 921 kB images alone need three files
    meta = bagio.read_metadata(tmp_path / "bag")
    assert meta["relative_file_paths"][:2] == ["bag_0.mcap", "bag_1.mcap"]
    assert sum(f["message_count"] for f in meta["files"]) == len(messages)
    bag = bagio.open_bag(tmp_path / "bag")
    assert [m.data for m in bag.messages()] == [data_of(m) for _, m, _ in messages]
    assert bag.topics["/jr3/wrench"].message_count == 1000
    with AnyReader([tmp_path / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        assert r.message_count == len(messages)


@pytest.mark.unit
def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    (tmp_path / "exists").mkdir()
    (tmp_path / "exists" / "x").write_text("")
    with pytest.raises(bagio.BagError, match="already exists"):
        bagio.BagWriter(tmp_path / "exists")
    with pytest.raises(bagio.BagError, match="compression 'gzip'"):
        bagio.BagWriter(tmp_path / "b1", compression="gzip")
    with bagio.BagWriter(tmp_path / "b2") as w:
        with pytest.raises(bagio.BagError, match="must be absolute"):
            w.add_topic("relative", "std_msgs/msg/String")
        with pytest.raises(bagio.BagError, match="no_pkg"):
            w.add_topic("/x", "no_pkg/msg/Y")
    with pytest.raises(bagio.BagError, match="does not exist"):
        bagio.open_bag(tmp_path / "missing")
    with pytest.raises(bagio.BagError, match="no .mcap"):
        bagio.open_bag(tmp_path / "exists")


# --------------------------------------------------------------------------------------------
# truncation (a killed recorder) and repair
# --------------------------------------------------------------------------------------------


def _killed_bag(tmp_path: Path) -> tuple[Path, list[bytes], int]:
    """A bag whose .mcap was cut in the middle of its last chunk, as after SIGKILL; returns
    (bag dir, the messages flushed before the cut, the file's full size)."""
    src = tmp_path / "src"
    w = bagio.BagWriter(src, chunk_size=1 << 30, flush_interval_s=1e9, metadata_interval_s=1e9)
    tid = w.add_topic("/jr3/wrench", "geometry_msgs/msg/WrenchStamped")
    flushed: list[bytes] = []
    for i in range(2000):
        msg = WrenchStamped()
        msg.header.stamp = stamp(T0 + i * 1_000_000)
        msg.wrench.force.z = float(i)
        data = data_of(msg)
        w.write(tid, T0 + i * 1_000_000, data)
        if i < 1500:
            flushed.append(data)
        if i == 1499:
            w.flush()
            bagio.write_metadata(src, w.topics, w.files)  # as the 1 s metadata timer does
            cut_dir = tmp_path / "killed"
            shutil.copytree(src, cut_dir)
            good = (src / "src_0.mcap").stat().st_size
    w.flush()
    full = (src / "src_0.mcap").read_bytes()
    w.close()
    killed = cut_dir / "src_0.mcap"
    killed.write_bytes(full[: good + (len(full) - good) // 2])  # half of the next chunk
    return cut_dir, flushed, good


@pytest.mark.unit
def test_truncated_bag_reads_and_repairs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag_dir, flushed, _ = _killed_bag(tmp_path)
    assert bagio.read_metadata(bag_dir)["message_count"] == 1500  # written before the "kill"
    bag = bagio.open_bag(bag_dir)
    assert [p.name for p in bag.truncated_files] == ["src_0.mcap"]
    assert [m.data for m in bag.messages()] == flushed
    assert bag.topics["/jr3/wrench"].message_count == 1500
    assert bag_cli.main(["info", str(bag_dir)]) == 0
    out = capsys.readouterr().out
    assert "truncated" in out and "Count: 1500" in out

    assert bag_cli.main(["repair", str(bag_dir)]) == 0
    assert "1500 messages kept" in capsys.readouterr().out
    assert (bag_dir / "src_0.mcap.truncated").is_file()
    repaired = bagio.open_bag(bag_dir)
    assert not repaired.truncated_files
    assert [m.data for m in repaired.messages()] == flushed
    assert bagio.read_metadata(bag_dir)["message_count"] == 1500
    with AnyReader([bag_dir], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert reader.message_count == 1500
        values = [
            reader.deserialize(raw, c.msgtype).wrench.force.z for c, _, raw in reader.messages()
        ]
    assert values == [float(i) for i in range(1500)]
    assert bagio.repair_bag(bag_dir).repaired == []  # idempotent


@pytest.mark.unit
def test_every_cut_point_yields_a_prefix(tmp_path: Path) -> None:
    bag_dir, flushed, good = _killed_bag(tmp_path)
    full = (bag_dir / "src_0.mcap").read_bytes()
    previous = 0
    for cut in [*range(8, 400, 37), good // 2, good - 1, good, good + 1, len(full)]:
        f = tmp_path / f"cut_{cut}.mcap"
        f.write_bytes(full[:cut])
        got = [m.data for m in bagio.open_bag(f).messages()]
        assert got == flushed[: len(got)], cut
        assert len(got) >= previous, cut
        assert len(got) == (1500 if cut >= good else len(got)), cut
        previous = len(got)
    assert previous == 1500


@pytest.mark.unit
def test_bag_cli_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert bag_cli.main(["info", str(tmp_path / "nope")]) == 1
    assert "does not exist" in capsys.readouterr().err
    write_bag(tmp_path / "bag", make_messages()[:50])
    assert bag_cli.main(["play", str(tmp_path / "bag"), "--topics", "/nope"]) == 1
    assert "/nope not in bag" in capsys.readouterr().err
    assert bag_cli.main(["record"]) == 1
    assert "give topics" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# reports
# --------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_report_plot_series_equal_bag_data(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    messages = make_messages()
    for i in range(20):  # a topic without header: plotted against log time
        messages.append(("/scalar", Float64(data=i * 0.5), T0 + i * 10_000_000))
    messages.sort(key=lambda m: m[2])
    write_bag(tmp_path / "bag", messages)
    out = tmp_path / "plots" / "fz.png"
    paths = ["/jr3/wrench.wrench.force.z", "/joint_states.position[1]", "/scalar.data"]
    assert report.main([str(tmp_path / "bag"), *sum((["--plot", p] for p in paths), []),
                        "-o", str(out)]) == 0  # fmt: skip
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000

    bag = bagio.open_bag(tmp_path / "bag")
    series = report.plot_fields(bag, paths, tmp_path / "again.png")
    expected: dict[str, tuple[list, list]] = {p: ([], []) for p in paths}
    with AnyReader([tmp_path / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for conn, log_time, raw in r.messages():
            m = r.deserialize(raw, conn.msgtype)
            if conn.topic == "/jr3/wrench":
                s = m.header.stamp
                expected[paths[0]][0].append(s.sec + s.nanosec * 1e-9)
                expected[paths[0]][1].append(m.wrench.force.z)
            elif conn.topic == "/joint_states":
                s = m.header.stamp
                expected[paths[1]][0].append(s.sec + s.nanosec * 1e-9)
                expected[paths[1]][1].append(m.position[1])
            elif conn.topic == "/scalar":
                expected[paths[2]][0].append(log_time * 1e-9)
                expected[paths[2]][1].append(m.data)
    t0 = min(v[0][0] for v in expected.values())
    for p in paths:
        t, v = series[p]
        assert len(t) == len(expected[p][0]) > 0, p
        np.testing.assert_allclose(t, np.asarray(expected[p][0]) - t0, atol=1e-6)
        np.testing.assert_array_equal(v, expected[p][1])
    raw = report.load_series(bag, ["/jr3/wrench.wrench.force.z"], "log")
    assert raw["/jr3/wrench.wrench.force.z"][0][0] == pytest.approx(T0 / 1e9)


@pytest.mark.unit
def test_report_errors_name_the_culprit(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    write_bag(tmp_path / "bag", make_messages()[:200])
    bag = bagio.open_bag(tmp_path / "bag")
    with pytest.raises(report.ReportError, match="names no recorded topic.*recorded topics"):
        report.load_series(bag, ["/nope.data"])
    with pytest.raises(report.ReportError, match="has no field 'forse'"):
        report.load_series(bag, ["/jr3/wrench.wrench.forse.z"])
    with pytest.raises(report.ReportError, match="not a number"):
        report.load_series(bag, ["/jr3/wrench.header.frame_id"])
    with pytest.raises(report.ReportError, match="not a number"):
        report.load_series(bag, ["/joint_states.position"])
    assert report.main([str(tmp_path / "bag"), "--plot", "/jr3/wrench"]) == 1
    assert "give a field of topic '/jr3/wrench'" in capsys.readouterr().err
    assert report.main([str(tmp_path / "bag")]) == 1
    assert report.main([str(tmp_path / "bag"), "--report", "no_such_report"]) == 1
    assert "unknown report 'no_such_report'" in capsys.readouterr().err


@pytest.mark.unit
def test_report_registry_runs_a_registered_report(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(report, "REPORTS", dict(report.REPORTS))

    @report.register_report("mean_force")
    def mean_force(bag: bagio.BagData, out_dir: Path, scale: float = 1.0) -> dict:
        """Mean normal force."""
        _, fz = report.load_series(bag, ["/jr3/wrench.wrench.force.z"])[
            "/jr3/wrench.wrench.force.z"
        ]
        result = {"mean_fz": float(np.mean(fz)) * scale, "n": len(fz)}
        (out_dir / "metrics.yaml").write_text(yaml.safe_dump(result))
        return result

    write_bag(tmp_path / "bag", make_messages())
    out_dir = tmp_path / "rep"
    rc = report.main([str(tmp_path / "bag"), "--report", "mean_force", "-o", str(out_dir),
                      "--option", "scale=2"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    metrics = yaml.safe_load((out_dir / "metrics.yaml").read_text())
    assert metrics["n"] == 1000
    expected = 2 * np.mean([np.sin(i / 50.0) for i in range(1000)])
    assert metrics["mean_fz"] == pytest.approx(expected)
    assert report.main(["--list"]) == 0
    assert "mean_force: Mean normal force." in capsys.readouterr().out
