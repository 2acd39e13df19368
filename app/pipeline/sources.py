"""Frame sources: a video file, a folder of images, one image. Decoded as a stream.

Video decoding runs in a background thread that feeds a small bounded queue, so decoding
overlaps detection and memory does not grow with the video's length. A decoder that stalls
for ``timeout_s`` raises :class:`SourceError` instead of hanging.

Every picture's size is read from its header (image files, the container of a video, a live
frame's bytes) before it is decoded: over ``max_pixels`` is a :class:`SourceError`, so a small
file announcing a huge picture (a decompression bomb) never reaches the decoder.
"""

from __future__ import annotations

import io
import os
import queue
import re
import struct
import threading
import warnings
from collections.abc import Iterator
from enum import StrEnum
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
from PIL import Image as PILImage

from app.pipeline.types import Frame, Image, SourceInfo

IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp"})
#: the largest picture decoded by default (the service's ``max_megapixels`` setting)
DEFAULT_MAX_PIXELS = 40_000_000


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

    def __init__(
        self,
        path: str | Path,
        *,
        timeout_s: float = 30.0,
        queue_size: int = 16,
        max_pixels: int = DEFAULT_MAX_PIXELS,
    ) -> None:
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
        check_pixels(self.path, width, height, max_pixels)
        expected = self._expected or None
        self.info = SourceInfo(str(self.path), self._expected, fps if fps > 0 else None, width, height, 0, expected)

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
    return len({header_size(f) for f in files}) == 1


class ImageFolderSource:
    """Every image of a folder, in natural file-name order (frame2 before frame10).

    ``images`` says what they are: ``frames`` of one video (tracked and smoothed like a video),
    ``photos`` (each read on its own), or ``auto`` (see :func:`looks_like_frames`).
    """

    def __init__(
        self, path: str | Path, *, images: ImageMode | str = ImageMode.AUTO, max_pixels: int = DEFAULT_MAX_PIXELS
    ) -> None:
        self.path = Path(path)
        self.max_pixels = max_pixels
        self.files = sorted(
            (p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()), key=_natural_key
        )
        if not self.files:
            raise SourceError(self.path, f"folder has no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
        mode = ImageMode(images)
        if mode is ImageMode.AUTO:
            mode = ImageMode.FRAMES if looks_like_frames(self.files) else ImageMode.PHOTOS
        first = _read_image(self.files[0], max_pixels)
        self._errors = 0
        self.decode_seconds = 0.0
        n = len(self.files)
        self.info = SourceInfo(str(self.path), n, None, first.shape[1], first.shape[0], 0, n, kind=str(mode))

    @property
    def decode_errors(self) -> int:
        return self._errors

    def __iter__(self) -> Iterator[Frame]:
        number = 0
        for file in self.files:
            _check_image_file(file, self.max_pixels)
            image = cv2.imread(str(file), cv2.IMREAD_COLOR)
            if image is None:
                self._errors += 1
                continue
            number += 1
            yield Frame(number, image, None, file.name)


class ImageSource:
    """One image as a one-frame recording."""

    def __init__(self, path: str | Path, *, max_pixels: int = DEFAULT_MAX_PIXELS) -> None:
        self.path = Path(path)
        _check_file(self.path)
        self._image = _read_image(self.path, max_pixels)
        self.decode_seconds = 0.0
        self.info = SourceInfo(str(self.path), 1, None, self._image.shape[1], self._image.shape[0], 0, 1, kind="image")

    @property
    def decode_errors(self) -> int:
        return 0

    def __iter__(self) -> Iterator[Frame]:
        yield Frame(1, self._image, None, self.path.name)


def open_source(
    path: str | Path,
    *,
    timeout_s: float = 30.0,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    topic: str | None = None,
    images: ImageMode | str = ImageMode.AUTO,
) -> FrameSource:
    """The right source for a path: a ROS bag (``topic``: its image topic), a folder of images
    (``images``: frames, photos or auto), an image, or a video."""
    from app.pipeline import rosbag

    p = Path(path)
    if rosbag.is_bag(p):
        return rosbag.RosBagSource(p, topic=topic, max_pixels=max_pixels)
    if topic is not None:
        raise SourceError(p, "--topic is for ROS bags (.bag, .db3, .mcap or a ROS 2 bag folder)")
    if p.is_dir():
        return ImageFolderSource(p, images=images, max_pixels=max_pixels)
    if p.suffix.lower() in IMAGE_SUFFIXES:
        return ImageSource(p, max_pixels=max_pixels)
    return VideoFileSource(p, timeout_s=timeout_s, max_pixels=max_pixels)


def check_pixels(name: str | Path, width: int, height: int, max_pixels: int) -> None:
    if width * height > max_pixels:
        raise SourceError(
            name,
            f"the picture is {width}x{height} ({width * height / 1e6:.1f} megapixels), over the limit of "
            f"{max_pixels / 1e6:g} megapixels (the max_megapixels setting); scale it down first",
        )


def header_size(data: bytes | Path) -> tuple[int, int] | None:
    """(width, height) from an image's header, without decoding its pixels; None if no image.
    PNG and JPEG bytes (live frames) are parsed here; files and other formats by Pillow."""
    head = data if isinstance(data, bytes) else _file_head(data)
    size = _png_size(head) or _jpeg_size(head)
    if size is not None:
        return size
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PILImage.DecompressionBombWarning)
            with PILImage.open(io.BytesIO(data) if isinstance(data, bytes) else data) as image:
                width, height = image.size
                return int(width), int(height)
    except PILImage.DecompressionBombError:  # over Pillow's own limit, 2 x 89 megapixels
        return (2 * int(PILImage.MAX_IMAGE_PIXELS or 0) + 1, 1)
    except (OSError, ValueError, SyntaxError):  # not an image Pillow knows, or a broken header
        return None


def _file_head(path: Path, size: int = 256 * 1024) -> bytes:
    """Enough of a file for its PNG or JPEG header (a JPEG's size may follow some EXIF segments)."""
    try:
        with path.open("rb") as f:
            return f.read(size)
    except OSError:
        return b""


def _png_size(data: bytes) -> tuple[int, int] | None:
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR" or len(data) < 24:
        return None
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


#: JPEG start-of-frame markers (baseline, progressive, lossless, ...): they carry the picture size
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    if data[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 9 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in _SOF:
            return int.from_bytes(data[i + 7 : i + 9], "big"), int.from_bytes(data[i + 5 : i + 7], "big")
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        i += 2 + int.from_bytes(data[i + 2 : i + 4], "big")
    return None


def decode_image(data: bytes, max_pixels: int = DEFAULT_MAX_PIXELS, *, name: str = "frame") -> Image:
    """A JPEG or PNG (or any image OpenCV reads) from bytes, its size checked from the header first."""
    size = header_size(data)
    if size is None:
        raise SourceError(name, "not a JPEG or PNG image")
    check_pixels(name, *size, max_pixels)
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise SourceError(name, "not a JPEG or PNG image OpenCV can decode")
    return image


def _check_file(path: Path) -> None:
    if not path.exists():
        raise SourceError(path, "no such file")
    if not path.is_file():
        raise SourceError(path, "not a regular file")
    if path.stat().st_size == 0:
        raise SourceError(path, "file is empty (0 bytes)")


def _check_image_file(path: Path, max_pixels: int) -> None:
    size = header_size(path)
    if size is not None:  # an unknown header is left to OpenCV, which may still read it
        check_pixels(path, *size, max_pixels)


def _read_image(path: Path, max_pixels: int) -> Image:
    _check_image_file(path, max_pixels)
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
        if mp4_cut_short(path):
            raise SourceError(
                path,
                "the file looks cut short: an MP4/MOV whose index (moov) is missing or whose last part "
                "ends early, as when a recording stops before it is finished or a copy breaks off; "
                "copy or export it again",
            )
        raise SourceError(path, "not a video OpenCV can decode (unknown container or codec)")
    return cap


def mp4_cut_short(path: Path) -> bool:
    """An MP4/MOV (first box ``ftyp``) whose top-level boxes run past the end of the file, or that
    has no ``moov`` box (the index, written last by most cameras)."""
    size = path.stat().st_size
    boxes: list[bytes] = []
    with path.open("rb") as f:
        offset = 0
        while offset + 8 <= size:
            f.seek(offset)
            length, kind = struct.unpack(">I4s", f.read(8))
            if length == 1:  # a 64-bit size follows
                if offset + 16 > size:
                    return True
                (length,) = struct.unpack(">Q", f.read(8))
            elif length == 0:  # to the end of the file
                length = size - offset
            if length < 8:
                return False  # not boxes at all
            boxes.append(kind)
            if boxes[0] != b"ftyp":
                return False
            if offset + length > size:
                return True
            offset += length
    return bool(boxes) and b"moov" not in boxes


def without_paths(text: str) -> str:
    """``text`` with each absolute path of this machine shortened to its last part (a failure reason a
    user sees names the file, never the server's folders). Only a path whose folder exists here is a
    server path: a ROS topic (``/pepper/camera/front/image_raw``) looks like one and is kept whole."""

    def shorten(m: re.Match[str]) -> str:
        return m.group(1) if os.path.isdir(os.path.dirname(m.group(0))) else m.group(0)

    return _ABSOLUTE_PATH.sub(shorten, text)


_ABSOLUTE_PATH = re.compile(r"(?<![\w.:/])/(?:[^\s/'\":]+/)+([^\s/'\":]+)")
