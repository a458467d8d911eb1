"""The tracker's offline mode on a recorded bag, and live tuning of the node's parameters."""

from __future__ import annotations

import sys

import numpy as np
import pytest

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_tracker_core import disc_frame  # noqa: E402

from visforce_runtime.testing import wait_for  # noqa: E402


def _write_bag(path, frames: list[np.ndarray]) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Image, Header, Time = (
        ts.types[n]
        for n in ("sensor_msgs/msg/Image", "std_msgs/msg/Header", "builtin_interfaces/msg/Time")
    )
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/camera/image_raw", "sensor_msgs/msg/Image", typestore=ts)
        for i, f in enumerate(frames):
            h, wd = f.shape[:2]
            msg = Image(
                header=Header(stamp=Time(sec=0, nanosec=i * 33_000_000), frame_id="cam"),
                height=h,
                width=wd,
                encoding="rgb8",
                is_bigendian=0,
                step=wd * 3,
                data=f.reshape(-1),
            )
            w.write(conn, i * 33_000_000, ts.serialize_cdr(msg, "sensor_msgs/msg/Image"))


@pytest.mark.unit
def test_offline_tracker_on_a_bag(tmp_path, capsys) -> None:
    from visforce_vision.offline import main

    truth = [(100.25 + 7 * i, 200.5 + 3 * i) for i in range(5)]
    frames = [disc_frame(u, v) for u, v in truth]
    frames.insert(2, np.full_like(frames[0], 60))  # marker gone in one frame: LOST
    _write_bag(tmp_path / "bag", frames)
    csv = tmp_path / "out.csv"
    assert main([str(tmp_path / "bag"), "--csv", str(csv)]) == 0
    rows = [line.split(",") for line in csv.read_text().splitlines()[1:]]
    assert [r[1] for r in rows] == ["TRACKING"] * 2 + ["LOST"] + ["TRACKING"] * 3
    got = [(float(r[2]), float(r[3])) for r in rows if r[1] == "TRACKING"]
    assert np.allclose(got, truth, atol=0.05)
    assert "frames: 6" in capsys.readouterr().out
    assert main([str(tmp_path / "bag"), "--topic", "/nope"]) == 1  # names the topics it has
    assert main([str(tmp_path / "bag"), "--param", "roi=3"]) != 0


@pytest.mark.node
@pytest.mark.timeout(60)
def test_tracker_parameters_are_tunable_live(ros, root) -> None:
    ros.start([str(root / "install/visforce_vision/lib/visforce_vision/tracker")])
    cli = [sys.executable, "-m", "visforce_cli.cli", "param"]
    assert wait_for(lambda: ros.run(cli + ["list", "/tracker"]).returncode == 0, 20.0, 0.5)
    ok = ros.run(cli + ["set", "/tracker", "roi_size", "48"])
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "48" in ros.run(cli + ["get", "/tracker", "roi_size"]).stdout
    bad = ros.run(cli + ["set", "/tracker", "s_min", "300"])
    assert bad.returncode != 0 and "s_min" in (bad.stdout + bad.stderr)
