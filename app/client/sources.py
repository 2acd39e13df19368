"""What a robot streams: a webcam, a video file, a camera URL or a ROS bag, as timed JPEG frames.

No model imports: the client runs on the robot. Files and bags carry their own clock (the video's
fps, the bag's header stamps) and are paced by it; cameras pace themselves.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.sources import IMAGE_SUFFIXES, SourceError

URL_SCHEMES = ("rtsp://", "rtsps://", "rtmp://", "http://", "https://", "udp://", "tcp://")


@dataclass(frozen=True, slots=True)
class TimedFrame:
    """A frame to send: its JPEG bytes and its time in the source (seconds from the first frame)."""

    jpeg: bytes
    time_s: float | None


@dataclass(frozen=True, slots=True)
class Encoding:
    jpeg_quality: int = 80
    #: longer side in pixels; larger frames are scaled down (0: keep the size)
    max_side: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError("--jpeg-quality must be between 1 and 100")
        if self.max_side < 0:
            raise ValueError("--max-side must be a number of pixels (0 keeps the size)")

    def encode(self, image: np.ndarray) -> bytes:
        h, w = image.shape[:2]
        if self.max_side and max(h, w) > self.max_side:
            scale = self.max_side / max(h, w)
            image = cv2.resize(
                image, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA
            )
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise SourceError("frame", "could not encode a frame as JPEG")
        return buf.tobytes()


class FrameFeed:
    """The frames of one source. ``live``: a camera (frames that cannot be sent are skipped, not
    waited for); otherwise a recording whose ``time_s`` paces the stream."""

    def __init__(self, spec: str, *, topic: str | None = None, encoding: Encoding | None = None) -> None:
        self.spec = spec
        self.encoding = encoding or Encoding()
        self.fps: float | None = None
        self.live = False
        self._frames = self._open(spec, topic)

    def _open(self, spec: str, topic: str | None) -> Iterator[tuple[np.ndarray, float | None]]:
        from app.pipeline import rosbag
        from app.pipeline.sources import open_source

        if spec.isdigit():
            self.live = True
            return self._capture(int(spec), spec)
        if spec.lower().startswith(URL_SCHEMES):
            self.live = True
            return self._capture(spec, spec)
        path = Path(spec)
        if not rosbag.is_bag(path) and topic is not None:
            raise SourceError(path, "--topic is for ROS bags (.bag, .db3, .mcap or a ROS 2 bag folder)")
        if path.is_dir() and not rosbag.is_bag(path) or path.suffix.lower() in IMAGE_SUFFIXES:
            raise SourceError(path, "stream a video, a ROS bag, a camera index (0) or a camera URL")
        source = open_source(path, topic=topic)
        self.fps = source.info.fps
        fps = self.fps
        return ((f.image, f.time_s if f.time_s is not None else _time(f.number, fps)) for f in source)

    def _capture(self, device: int | str, name: str) -> Iterator[tuple[np.ndarray, float | None]]:
        cap = cv2.VideoCapture(device)
        if not cap.isOpened():
            cap.release()
            what = f"camera {device}" if isinstance(device, int) else "the camera URL"
            raise SourceError(name, f"cannot open {what} (is it connected, the URL right, the stream up?)")
        fps = cap.get(cv2.CAP_PROP_FPS)
        self.fps = fps if 0 < fps < 240 else None

        def frames() -> Iterator[tuple[np.ndarray, float | None]]:
            try:
                failures = 0
                while failures < 50:
                    ok, image = cap.read()
                    if not ok:
                        failures += 1
                        continue
                    failures = 0
                    yield image, None
            finally:
                cap.release()

        return frames()

    def __iter__(self) -> Iterator[TimedFrame]:
        for image, time_s in self._frames:
            yield TimedFrame(self.encoding.encode(image), time_s)


def _time(number: int, fps: float | None) -> float | None:
    return (number - 1) / fps if fps else None
