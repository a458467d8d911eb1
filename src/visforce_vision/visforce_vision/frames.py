"""Frame sources for tuning and benchmarking the tracker offline: bags and synthetic frames."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np


def bag_frames(bag: str | Path, topic: str = "/camera/image_raw") -> Iterator[tuple[int, dict]]:
    """Yield (stamp_ns, image fields) for every sensor_msgs/Image on ``topic`` in a rosbag2
    directory or .mcap file. The fields are those of the message: data, width, height, step,
    encoding, as :meth:`MarkerTracker.track` takes them."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            topics = sorted({c.topic for c in reader.connections})
            raise ValueError(f"topic {topic} is not in {bag}; it has: {', '.join(topics)}")
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            yield stamp, dict(
                data=np.asarray(msg.data, np.uint8),
                width=msg.width,
                height=msg.height,
                step=msg.step,
                encoding=msg.encoding,
            )


def synthetic_frames(
    n: int, width: int = 640, height: int = 480, radius: float = 5.0, seed: int = 0
) -> Iterator[tuple[np.ndarray, tuple[float, float]]]:
    """Yield (rgb frame, true centre) for a red anti-aliased disc moving on a Lissajous path
    over a textured grey background with sensor noise (a stand-in for the sim's camera)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width]
    base = (55 + 10 * np.sin(xx / 37.0) * np.cos(yy / 23.0)).astype(np.float32)
    bg = np.repeat(base[..., None], 3, axis=2)
    ss = 4
    offs = (np.arange(ss) + 0.5) / ss - 0.5
    for i in range(n):
        t = i / 30.0
        u = width / 2 + 0.35 * width * np.sin(0.7 * t)
        v = height / 2 + 0.35 * height * np.sin(1.1 * t + 0.4)
        img = bg + rng.normal(0.0, 1.5, bg.shape).astype(np.float32)
        x0, y0 = int(u - radius - 2), int(v - radius - 2)
        sz = int(2 * radius + 5)
        ys, xs = np.mgrid[y0 : y0 + sz, x0 : x0 + sz]
        sx = xs[..., None, None] + offs[None, None, None, :]
        sy = ys[..., None, None] + offs[None, None, :, None]
        a = (((sx - u) ** 2 + (sy - v) ** 2) <= radius**2).mean(axis=(2, 3))[..., None]
        patch = img[y0 : y0 + sz, x0 : x0 + sz]
        img[y0 : y0 + sz, x0 : x0 + sz] = a * np.array([255, 25, 20], np.float32) + (1 - a) * patch
        yield np.clip(img, 0, 255).astype(np.uint8), (float(u), float(v))
