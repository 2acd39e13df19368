"""Frame sources: a video file, a folder of images, one image. Decoded as a stream.

Video decoding runs in a background thread that feeds a small bounded queue, so decoding
overlaps detection and memory does not grow with the video's length. A decoder that stalls
for ``timeout_s`` raises :class:`SourceError` instead of hanging.
"""

from __future__ import annotations

import queue
import re
import threading
from collections.abc import Iterator
from enum import StrEnum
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


class ImageMode(StrEnum):
    """What a folder of images is: frames of one video, or unrelated photos."""

    AUTO = "auto"
    FRAMES = "frames"
    PHOTOS = "photos"


_NUMBERED = re.compile(r"^(.*?)(\d+)$")


def _natural_key(path: Path) -> tuple[str, int, str]:
    m = _NUMBERED.match(path.stem)
    return (m.group(1), int(m.group(2)), path.name) if m else (path.stem, -1, path.name)


def looks_like_frames(files: list[Path]) -> bool:
    """The ``auto`` rule: a folder is a video's frames only when every name is one prefix and a
    number, the numbers run consecutively (no gap, no repeat), and every image has the same size.
    Anything else (a photo collection, a mix of sizes, gaps) is taken as unrelated photos, which
    is the safe reading: no face is tracked or smoothed into another photo's face."""
    if len(files) < 2:
        return False
    matches = [_NUMBERED.match(f.stem) for f in files]
    if any(m is None for m in matches):
        return False
    prefixes = {m.group(1) for m in matches if m}
    suffixes = {f.suffix.lower() for f in files}
    numbers = sorted(int(m.group(2)) for m in matches if m)
    if len(prefixes) != 1 or len(suffixes) != 1 or numbers != list(range(numbers[0], numbers[0] + len(numbers))):
        return False
    return len({_image_size(f) for f in files}) == 1


def _image_size(path: Path) -> tuple[int, int] | None:
    """Width and height from the file's header (no decoding); None if unreadable."""
    from PIL import Image as PILImage

    try:
        with PILImage.open(path) as im:
            return im.size
    except (OSError, ValueError):
        return None


class ImageFolderSource:
    """Every image of a folder, in natural file-name order (frame2 before frame10).

    ``images`` says what they are: ``frames`` of one video (tracked and smoothed like a video),
    ``photos`` (each read on its own), or ``auto`` (see :func:`looks_like_frames`).
    """

    def __init__(self, path: str | Path, *, images: ImageMode | str = ImageMode.AUTO) -> None:
        self.path = Path(path)
        self.files = sorted(
            (p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()), key=_natural_key
        )
        if not self.files:
            raise SourceError(self.path, f"folder has no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
        mode = ImageMode(images)
        if mode is ImageMode.AUTO:
            mode = ImageMode.FRAMES if looks_like_frames(self.files) else ImageMode.PHOTOS
        first = _read_image(self.files[0])
        self._errors = 0
        self.decode_seconds = 0.0
        self.info = SourceInfo(str(self.path), len(self.files), None, first.shape[1], first.shape[0], kind=str(mode))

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
        self.info = SourceInfo(str(self.path), 1, None, self._image.shape[1], self._image.shape[0], kind="image")

    @property
    def decode_errors(self) -> int:
        return 0

    def __iter__(self) -> Iterator[Frame]:
        yield Frame(1, self._image, None, self.path.name)


def open_source(path: str | Path, *, timeout_s: float = 30.0, images: ImageMode | str = ImageMode.AUTO) -> FrameSource:
    """The right source for a path: a folder of images (``images``: frames, photos or auto), an
    image, or a video."""
    p = Path(path)
    if p.is_dir():
        return ImageFolderSource(p, images=images)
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
