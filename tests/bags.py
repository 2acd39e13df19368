"""Small real ROS bags for tests, written with rosbags' own writers from real video frames."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.types import Image

ROOT = Path(__file__).resolve().parents[1]
DEMO_CLIP = ROOT / "app" / "assets" / "demo" / "single_face.mp4"


def video_frames(path: Path = DEMO_CLIP, limit: int | None = None) -> list[Image]:
    cap = cv2.VideoCapture(str(path))
    frames: list[Image] = []
    while limit is None or len(frames) < limit:
        ok, image = cap.read()
        if not ok:
            break
        frames.append(image)
    cap.release()
    return frames


def _encode(image: Image, encoding: str, pad: int) -> tuple[bytes, int]:
    """Pixels of a BGR image in a ROS encoding, and the row step (with ``pad`` bytes of padding)."""
    if encoding == "bgr8":
        pixels = image
    elif encoding == "rgb8":
        pixels = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    elif encoding == "mono8":
        pixels = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    elif encoding == "mono16":
        pixels = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype("<u2") * 257
    elif encoding in ("yuv422", "uyvy"):
        pixels = cv2.cvtColor(image, cv2.COLOR_BGR2YUV_UYVY)
    elif encoding == "yuyv":
        pixels = cv2.cvtColor(image, cv2.COLOR_BGR2YUV_YUYV)
    else:
        raise ValueError(encoding)
    rows = np.ascontiguousarray(pixels).reshape(image.shape[0], -1).view(np.uint8)
    if pad:
        rows = np.concatenate([rows, np.zeros((rows.shape[0], pad), np.uint8)], axis=1)
    return rows.tobytes(), rows.shape[1]


def write_bag(
    path: Path,
    frames: Sequence[Image],
    *,
    ros: int = 1,
    kind: str = "raw",
    encoding: str = "bgr8",
    pad: int = 0,
    topic: str = "/pepper/camera/front/image_raw",
    stamps_s: Sequence[float] | None = None,
    storage: str = "sqlite3",
    extra_topics: Sequence[tuple[str, str]] = (),
    compress: bool = False,
    start_s: float = 1_700_000_000.0,
) -> Path:
    """A bag with ``frames`` on ``topic`` (``kind`` raw: sensor_msgs/Image in ``encoding``; jpeg or
    png: sensor_msgs/CompressedImage), stamped at ``start_s + stamps_s`` (15 fps by default).

    ``extra_topics`` adds one message of each (topic, "image" | "string"). ROS 2: ``path`` is the bag
    folder; ``storage`` sqlite3 or mcap."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    t = store.types
    stamps = list(stamps_s) if stamps_s is not None else [i / 15 for i in range(len(frames))]

    def header(sec: float) -> object:
        ns = round((start_s + sec) * 1e9)
        stamp = t["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        if ros == 1:
            return t["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id="camera")
        return t["std_msgs/msg/Header"](stamp=stamp, frame_id="camera")

    def image_msg(image: Image, sec: float) -> tuple[str, object]:
        if kind == "raw":
            data, step = _encode(image, encoding, pad)
            msg = t["sensor_msgs/msg/Image"](
                header=header(sec),
                height=image.shape[0],
                width=image.shape[1],
                encoding=encoding,
                is_bigendian=0,
                step=step,
                data=np.frombuffer(data, np.uint8),
            )
            return "sensor_msgs/msg/Image", msg
        ok, buf = cv2.imencode(".jpg" if kind == "jpeg" else ".png", image)
        assert ok
        msg = t["sensor_msgs/msg/CompressedImage"](header=header(sec), format=kind, data=buf.reshape(-1))
        return "sensor_msgs/msg/CompressedImage", msg

    serialize = store.serialize_ros1 if ros == 1 else store.serialize_cdr
    if ros == 1:
        from rosbags.rosbag1 import Writer as Writer1

        writer: object = Writer1(path)
        if compress:
            writer.set_compression(Writer1.CompressionFormat.LZ4)  # type: ignore[attr-defined]
            writer.chunk_threshold = 64 * 1024  # type: ignore[attr-defined]
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer as w:  # type: ignore[attr-defined]
        conns: dict[tuple[str, str], object] = {}

        def put(name: str, msgtype: str, msg: object, sec: float) -> None:
            if (name, msgtype) not in conns:
                conns[(name, msgtype)] = w.add_connection(name, msgtype, typestore=store)
            w.write(conns[(name, msgtype)], round((start_s + sec) * 1e9), serialize(msg, msgtype))

        for image, sec in zip(frames, stamps, strict=True):
            put(topic, *image_msg(image, sec), sec)
        first = stamps[0] if stamps else 0.0
        for name, what in extra_topics:
            if what == "image":
                put(name, *image_msg(frames[0], first), first)
            else:
                put(name, "std_msgs/msg/String", t["std_msgs/msg/String"](data="hello"), first)
    return path


def storage_file(bag_dir: Path) -> Path:
    """The one storage file (.db3 or .mcap) inside a ROS 2 bag folder."""
    (found,) = [p for p in bag_dir.iterdir() if p.suffix in (".db3", ".mcap")]
    return found
