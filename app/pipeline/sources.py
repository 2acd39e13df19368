"""Frame sources: a video file, a folder of images, one image. Decoded as a stream.

Video decoding runs in a background thread that feeds a small bounded queue, so decoding
overlaps detection and memory does not grow with the video's length. A decoder that stalls
for ``timeout_s`` raises :class:`SourceError` instead of hanging.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from app.pipeline.types import Frame, Image, SourceInfo

IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp"})


class SourceError(Exception):
    """An input the engine cannot read. The message names the file and the reason."""

    def __init__(self, path: str | Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = str(path)
        self.reason = reason


class FrameSource(Protocol):
    info: SourceInfo

    def __iter__(self) -> Iterator[Frame]: ...

    @property
    def decode_errors(self) -> int: ...


class VideoFileSource:
    """A video file OpenCV/FFmpeg can read (mp4, avi, mkv, mov, ...)."""

    #: consecutive failed reads after which the rest of the file is taken as unreadable
    MAX_CONSECUTIVE_FAILURES = 25

    def __init__(self, path: str | Path, *, timeout_s: float = 30.0, queue_size: int = 16) -> None:
        self.path = Path(path)
        self.timeout_s = timeout_s
        self.queue_size = queue_size
        self._errors = 0
        self.decode_seconds = 0.0
        _check_file(self.path)
        cap = _open_with_timeout(self.path, timeout_s)
        try:
            fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
            self._expected = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            width, height = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        finally:
            cap.release()
        if width <= 0 or height <= 0:
            raise SourceError(self.path, "not a video OpenCV can decode (no picture size)")
        self.info = SourceInfo(str(self.path), self._expected, fps if fps > 0 else None, width, height)

    @property
    def decode_errors(self) -> int:
        return self._errors

    def __iter__(self) -> Iterator[Frame]:
        frames: queue.Queue[Image | BaseException | None] = queue.Queue(self.queue_size)
        stop = threading.Event()
        worker = threading.Thread(target=self._decode, args=(frames, stop), daemon=True, name="decode")
        worker.start()
        fps = self.info.fps
        number = 0
        try:
            while True:
                try:
                    item = frames.get(timeout=self.timeout_s)
                except queue.Empty:
                    raise SourceError(self.path, f"decoding stalled for {self.timeout_s:.0f} s") from None
                if item is None:
                    break
                if isinstance(item, BaseException):
                    raise item
                number += 1
                yield Frame(number, item, (number - 1) / fps if fps else None)
        finally:
            stop.set()
            while worker.is_alive():  # unblock a producer waiting on a full queue
                try:
                    frames.get_nowait()
                except queue.Empty:
                    worker.join(0.05)
        if number == 0:
            raise SourceError(self.path, "no frame could be decoded (truncated file or unsupported codec)")

    def _decode(self, out: queue.Queue[Image | BaseException | None], stop: threading.Event) -> None:
        import time

        cap = cv2.VideoCapture(str(self.path))
        decoded = failures = 0
        try:
            while not stop.is_set():
                t0 = time.perf_counter()
                ok, image = cap.read()
                self.decode_seconds += time.perf_counter() - t0
                if ok:
                    # failed reads followed by a good frame were bad frames; failed reads at the end
                    # are the end (containers often announce a few frames more than they hold)
                    decoded += 1
                    self._errors += failures
                    failures = 0
                    out.put(np.asarray(image, dtype=np.uint8))
                    continue
                if decoded == 0 or decoded + self._errors + failures >= self._expected - 1:
                    break
                failures += 1
                if failures >= self.MAX_CONSECUTIVE_FAILURES:
                    break
        except BaseException as exc:  # surfaced in the consumer thread
            out.put(exc)
        finally:
            cap.release()
            if not stop.is_set():
                out.put(None)


class ImageFolderSource:
    """Every image of a folder, in sorted file-name order, as consecutive frames."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
        if not self.files:
            raise SourceError(self.path, f"folder has no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
        first = _read_image(self.files[0])
        self._errors = 0
        self.decode_seconds = 0.0
        self.info = SourceInfo(str(self.path), len(self.files), None, first.shape[1], first.shape[0])

    @property
    def decode_errors(self) -> int:
        return self._errors

    def __iter__(self) -> Iterator[Frame]:
        number = 0
        for file in self.files:
            image = cv2.imread(str(file), cv2.IMREAD_COLOR)
            if image is None:
                self._errors += 1
                continue
            number += 1
            yield Frame(number, image, None, file.name)


class ImageSource:
    """One image as a one-frame recording."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        _check_file(self.path)
        self._image = _read_image(self.path)
        self.decode_seconds = 0.0
        self.info = SourceInfo(str(self.path), 1, None, self._image.shape[1], self._image.shape[0])

    @property
    def decode_errors(self) -> int:
        return 0

    def __iter__(self) -> Iterator[Frame]:
        yield Frame(1, self._image, None, self.path.name)


def open_source(path: str | Path, *, timeout_s: float = 30.0, topic: str | None = None) -> FrameSource:
    """The right source for a path: a ROS bag (``topic``: its image topic), a folder of images,
    an image, or a video."""
    from app.pipeline import rosbag

    p = Path(path)
    if rosbag.is_bag(p):
        return rosbag.RosBagSource(p, topic=topic)
    if topic is not None:
        raise SourceError(p, "--topic is for ROS bags (.bag, .db3, .mcap or a ROS 2 bag folder)")
    if p.is_dir():
        return ImageFolderSource(p)
    if p.suffix.lower() in IMAGE_SUFFIXES:
        return ImageSource(p)
    return VideoFileSource(p, timeout_s=timeout_s)


def _check_file(path: Path) -> None:
    if not path.exists():
        raise SourceError(path, "no such file")
    if not path.is_file():
        raise SourceError(path, "not a regular file")
    if path.stat().st_size == 0:
        raise SourceError(path, "file is empty (0 bytes)")


def _read_image(path: Path) -> Image:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise SourceError(path, "not an image OpenCV can decode")
    return image


def _open_with_timeout(path: Path, timeout_s: float) -> cv2.VideoCapture:
    result: list[cv2.VideoCapture] = []
    opener = threading.Thread(target=lambda: result.append(cv2.VideoCapture(str(path))), daemon=True)
    opener.start()
    opener.join(timeout_s)
    if not result:
        raise SourceError(path, f"opening the file took more than {timeout_s:.0f} s")
    cap = result[0]
    if not cap.isOpened():
        cap.release()
        raise SourceError(path, "not a video OpenCV can decode (unknown container or codec)")
    return cap
