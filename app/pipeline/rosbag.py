"""ROS bags as a frame source: ROS 1 ``.bag``, ROS 2 bag folders, ``.db3`` and ``.mcap`` files.

Read with the pure-Python ``rosbags`` package (no ROS installation). Frames come from one
``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` topic (``image_transport``'s
``/compressed`` topics included) and are converted to BGR. Frame times are the messages' header
stamps relative to the first frame: the robot's clock, so a gap in the stream (dropped camera
frames) stays a gap and does not shift later frames. The frame rate is measured: the median
interval between the stamps of the first :data:`FPS_SAMPLE` frames.
"""

from __future__ import annotations

import statistics
import struct
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.pipeline.sources import SourceError, check_pixels, header_size
from app.pipeline.types import Frame, Image, SourceInfo

BAG_SUFFIXES = frozenset({".bag", ".db3", ".mcap"})
RAW_IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
IMAGE_TYPES = (RAW_IMAGE, COMPRESSED_IMAGE)
#: how many frames' stamps the reported fps is measured on
FPS_SAMPLE = 500

# ROS Bayer names -> OpenCV codes (OpenCV names the pattern from the second row, as cv_bridge maps it)
_BAYER = {
    "bayer_rggb8": cv2.COLOR_BayerBG2BGR,
    "bayer_bggr8": cv2.COLOR_BayerRG2BGR,
    "bayer_gbrg8": cv2.COLOR_BayerGR2BGR,
    "bayer_grbg8": cv2.COLOR_BayerGB2BGR,
}
#: raw encodings read, with their bytes per pixel
_BYTES_PER_PIXEL = {
    "bgr8": 3,
    "rgb8": 3,
    "8uc3": 3,
    "bgra8": 4,
    "rgba8": 4,
    "8uc4": 4,
    "mono8": 1,
    "8uc1": 1,
    "mono16": 2,
    "16uc1": 2,
    "yuv422": 2,
    "uyvy": 2,
    "yuyv": 2,
    "yuv422_yuy2": 2,
    **dict.fromkeys(_BAYER, 1),
}
RAW_ENCODINGS = tuple(sorted(_BYTES_PER_PIXEL))


@dataclass(frozen=True, slots=True)
class TopicInfo:
    topic: str
    msgtype: str
    count: int

    @property
    def is_image(self) -> bool:
        return self.msgtype in IMAGE_TYPES

    def describe(self) -> str:
        return f"{self.topic} ({self.msgtype.replace('/msg/', '/')}, {self.count} messages)"


@dataclass(frozen=True, slots=True)
class BagInfo:
    path: str
    format: str
    topics: tuple[TopicInfo, ...]
    start_ns: int
    end_ns: int

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / 1e9

    @property
    def messages(self) -> int:
        return sum(t.count for t in self.topics)

    @property
    def image_topics(self) -> tuple[TopicInfo, ...]:
        return tuple(t for t in self.topics if t.is_image)


def is_bag(path: str | Path) -> bool:
    """A ROS bag by its name: a ``.bag``/``.db3``/``.mcap`` file or a folder with ``metadata.yaml``."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix.lower() in BAG_SUFFIXES


def _make_reader(path: Path) -> tuple[Any, str, bool]:
    """The rosbags reader for a path, the format's name, and whether it is ROS 2 (CDR)."""
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2
    from rosbags.rosbag2.storage_mcap import McapReader
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

    if path.is_dir():
        return Reader2(path), "ROS 2 bag folder", True
    suffix = path.suffix.lower()
    if suffix == ".bag":
        return Reader1(path), "ROS 1 bag", False
    if suffix == ".db3":
        return Sqlite3Reader(path), "ROS 2 bag file (sqlite3)", True
    if suffix == ".mcap":
        return McapReader(path), "ROS 2 bag file (mcap)", True
    raise SourceError(path, f"not a ROS bag (expected {', '.join(sorted(BAG_SUFFIXES))} or a bag folder)")


@contextmanager
def _open_bag(path: Path) -> Iterator[tuple[Any, str, bool]]:
    if not path.exists():
        raise SourceError(path, "no such file or folder")
    if path.is_file() and path.stat().st_size == 0:
        raise SourceError(path, "file is empty (0 bytes)")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise SourceError(path, "folder is not a ROS 2 bag (it has no metadata.yaml)")
    reader, fmt, ros2 = _make_reader(path)
    try:
        reader.open()
    except Exception as exc:  # whatever the bag's bytes make the reader raise
        raise SourceError(path, f"not a readable {fmt}: {_reason(exc)}") from None
    try:
        yield reader, fmt, ros2
    finally:
        reader.close()


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().rstrip(".") or type(exc).__name__
    return " ".join(text.split())


def _topics(reader: Any) -> tuple[TopicInfo, ...]:
    counts: dict[tuple[str, str], int] = {}
    for c in reader.connections:
        key = (c.topic, c.msgtype)
        counts[key] = counts.get(key, 0) + int(c.msgcount)
    return tuple(TopicInfo(topic, msgtype, n) for (topic, msgtype), n in sorted(counts.items()))


def inspect_bag(path: str | Path) -> BagInfo:
    """The topics of a bag, with their types and message counts, and its time span."""
    p = Path(path)
    with _open_bag(p) as (reader, fmt, _):
        meta = getattr(reader, "metadata", None)
        if meta is not None:
            start, end = int(meta.start_time), int(meta.end_time)
        else:
            start, end = int(reader.start_time), int(reader.end_time)
        topics = _topics(reader)
    if not any(t.count for t in topics):
        start = end = 0
    return BagInfo(str(p), fmt, topics, start, end)


def choose_topic(info: BagInfo, topic: str | None) -> TopicInfo:
    """The image topic to read: the one asked for, else the only one; otherwise a SourceError."""
    images = info.image_topics
    if topic is not None:
        found = next((t for t in info.topics if t.topic == topic), None)
        if found is None:
            listing = "; ".join(t.describe() for t in images) or "none"
            raise SourceError(info.path, f"no topic {topic} in the bag (image topics: {listing})")
        if not found.is_image:
            raise SourceError(
                info.path, f"topic {topic} is {found.msgtype}, not sensor_msgs/Image or sensor_msgs/CompressedImage"
            )
        return found
    if not images:
        listing = "; ".join(t.describe() for t in info.topics) or "none"
        raise SourceError(
            info.path, f"no image topic (sensor_msgs/Image or CompressedImage) in the bag; its topics: {listing}"
        )
    if len(images) > 1:
        listing = "; ".join(t.describe() for t in images)
        raise SourceError(info.path, f"{len(images)} image topics, choose one with --topic: {listing}")
    return images[0]


def header_stamp_ns(raw: bytes | memoryview, ros2: bool) -> int:
    """The header stamp of a serialized Image/CompressedImage, read without deserializing the pixels."""
    if ros2:  # CDR: 4-byte encapsulation (byte 1: 1 = little endian), then int32 sec, uint32 nanosec
        order = "<" if raw[1] == 1 else ">"
        sec, nsec = struct.unpack_from(order + "iI", raw, 4)
    else:  # ROS 1: uint32 seq, uint32 secs, uint32 nsecs
        sec, nsec = struct.unpack_from("<II", raw, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def measured_fps(stamps_ns: Sequence[int]) -> float | None:
    """Frames per second from the median positive interval between consecutive stamps."""
    gaps = [b - a for a, b in zip(stamps_ns, stamps_ns[1:], strict=False) if b > a]
    if not gaps:
        return None
    return 1e9 / statistics.median(gaps)


def raw_to_bgr(encoding: str, width: int, height: int, step: int, data: np.ndarray, bigendian: bool = False) -> Image:
    """A ``sensor_msgs/Image`` payload as a BGR uint8 image; ``step`` padding is cut off.

    Raises ValueError naming the encoding when it is not one we read or the data is short.
    """
    enc = encoding.lower()
    bpp = _BYTES_PER_PIXEL.get(enc)
    if bpp is None:
        raise ValueError(f"unknown image encoding {encoding!r} (supported: {', '.join(RAW_ENCODINGS)})")
    row = width * bpp
    step = step or row
    if step < row or data.size < step * (height - 1) + row or width <= 0 or height <= 0:
        raise ValueError(f"{encoding} image of {width}x{height} with step {step} needs more than {data.size} bytes")
    if data.size < step * height:  # the last row's padding may be missing
        data = np.concatenate([data, np.zeros(step * height - data.size, np.uint8)])
    rows = data[: step * height].reshape(height, step)[:, :row]
    if enc in ("mono16", "16uc1"):
        wide = rows.copy().view(">u2" if bigendian else "<u2").reshape(height, width)
        grey: Image = cv2.cvtColor((wide >> 8).astype(np.uint8), cv2.COLOR_GRAY2BGR)
        return grey
    pixels = np.ascontiguousarray(rows).reshape(height, width, bpp)
    converters: dict[str, Callable[[np.ndarray], np.ndarray]] = {
        "bgr8": lambda a: a,
        "8uc3": lambda a: a,
        "rgb8": lambda a: cv2.cvtColor(a, cv2.COLOR_RGB2BGR),
        "bgra8": lambda a: cv2.cvtColor(a, cv2.COLOR_BGRA2BGR),
        "8uc4": lambda a: cv2.cvtColor(a, cv2.COLOR_BGRA2BGR),
        "rgba8": lambda a: cv2.cvtColor(a, cv2.COLOR_RGBA2BGR),
        "mono8": lambda a: cv2.cvtColor(a, cv2.COLOR_GRAY2BGR),
        "8uc1": lambda a: cv2.cvtColor(a, cv2.COLOR_GRAY2BGR),
        "yuv422": lambda a: cv2.cvtColor(a, cv2.COLOR_YUV2BGR_UYVY),
        "uyvy": lambda a: cv2.cvtColor(a, cv2.COLOR_YUV2BGR_UYVY),
        "yuyv": lambda a: cv2.cvtColor(a, cv2.COLOR_YUV2BGR_YUYV),
        "yuv422_yuy2": lambda a: cv2.cvtColor(a, cv2.COLOR_YUV2BGR_YUYV),
    }
    converted = cv2.cvtColor(pixels, _BAYER[enc]) if enc in _BAYER else converters[enc](pixels)
    return np.ascontiguousarray(converted, dtype=np.uint8)


def compressed_to_bgr(fmt: str, data: np.ndarray) -> Image:
    """A ``sensor_msgs/CompressedImage`` (jpeg, png) as a BGR image."""
    if "compresseddepth" in fmt.lower():
        raise ValueError(f"compressed depth images ({fmt!r}) are not camera pictures")
    image = cv2.imdecode(np.asarray(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"a compressed image (format {fmt!r}) OpenCV cannot decode; jpeg and png are read")
    return np.asarray(image, dtype=np.uint8)


def _typestore(ros2: bool) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)


class RosBagSource:
    """One image topic of a ROS bag, frame by frame, with the header stamps as frame times."""

    def __init__(self, path: str | Path, *, topic: str | None = None, max_pixels: int | None = None) -> None:
        self.path = Path(path)
        self.max_pixels = max_pixels
        self.bag = inspect_bag(self.path)
        self.topic = choose_topic(self.bag, topic)
        if self.topic.count == 0:
            raise SourceError(self.path, f"topic {self.topic.topic} has no messages")
        self.decode_seconds = 0.0
        self._errors = 0
        stamps: list[int] = []
        first: Image | None = None
        with closing(self._raw_messages()) as messages:
            for raw, stamp in messages:
                if first is None:
                    first = self._decode(self._deserialize(raw))
                stamps.append(stamp)
                if len(stamps) >= FPS_SAMPLE:
                    break
        assert first is not None
        self.first_stamp_ns = stamps[0]
        self.info = SourceInfo(
            str(self.path), self.topic.count, measured_fps(stamps), int(first.shape[1]), int(first.shape[0])
        )

    @property
    def decode_errors(self) -> int:
        return self._errors

    def _fail(self, reason: str) -> SourceError:
        return SourceError(self.path, f"topic {self.topic.topic}: {reason}")

    def _raw_messages(self) -> Generator[tuple[bytes, int], None, None]:
        """(serialized message, header stamp in ns) in the bag's order; bag time where no stamp was set."""
        with _open_bag(self.path) as (reader, _, ros2):
            self._ros2 = ros2
            self._store = _typestore(ros2)
            conns = [c for c in reader.connections if c.topic == self.topic.topic]
            messages = reader.messages(connections=conns)
            count = 0
            while True:
                try:
                    item = next(messages, None)
                    if item is None:
                        return
                    _, bag_ns, raw = item
                    stamp = header_stamp_ns(raw, ros2)
                except Exception as exc:  # any failure to read stored data: lz4/bz2/zstd, index, record
                    raise self._fail(f"corrupt data after {count} messages ({_reason(exc)})") from None
                count += 1
                yield bytes(raw), stamp if stamp > 0 else int(bag_ns)

    def _deserialize(self, raw: bytes) -> Any:
        try:
            if self._ros2:
                return self._store.deserialize_cdr(raw, self.topic.msgtype)
            return self._store.deserialize_ros1(raw, self.topic.msgtype)
        except Exception as exc:  # a message cut short or of another definition
            raise self._fail(f"a message that is not a valid {self.topic.msgtype} ({_reason(exc)})") from None

    def _decode(self, msg: Any) -> Image:
        try:
            if self.topic.msgtype == COMPRESSED_IMAGE:
                if self.max_pixels is not None:  # a compressed bomb is refused from its header
                    size = header_size(bytes(msg.data))
                    if size is not None:
                        check_pixels(self.topic.topic, *size, self.max_pixels)
                return compressed_to_bgr(msg.format, msg.data)
            if self.max_pixels is not None:
                check_pixels(self.topic.topic, int(msg.width), int(msg.height), self.max_pixels)
            return raw_to_bgr(msg.encoding, msg.width, msg.height, msg.step, msg.data, bool(msg.is_bigendian))
        except ValueError as exc:
            raise self._fail(str(exc)) from None

    def __iter__(self) -> Iterator[Frame]:
        for number, (raw, stamp) in enumerate(self._raw_messages(), start=1):
            t0 = time.perf_counter()
            image = self._decode(self._deserialize(raw))
            self.decode_seconds += time.perf_counter() - t0
            yield Frame(number, image, (stamp - self.first_stamp_ns) / 1e9)
