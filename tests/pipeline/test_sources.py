from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.pipeline.sources import ImageFolderSource, SourceError, VideoFileSource, open_source
from tests.conftest import VIDEOS


def test_video_streams_every_frame_once_in_order() -> None:
    source = open_source(VIDEOS / "single_face.mp4")
    numbers = [f.number for f in source]
    assert numbers == list(range(1, 73))
    assert source.info.width == 640 and source.info.height == 360 and source.info.fps == pytest.approx(30.0)


def test_stopping_early_stops_the_decoder() -> None:
    source = VideoFileSource(VIDEOS / "WolfgangLanger_Pexels.mp4", queue_size=2)
    for frame in source:
        if frame.number == 3:
            break  # the generator's cleanup must not hang on the full queue


def test_image_folder_in_file_name_order(tmp_path: Path) -> None:
    for name in ["b.png", "a.jpg", "c.png"]:
        cv2.imwrite(str(tmp_path / name), np.zeros((20, 30, 3), np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    source = ImageFolderSource(tmp_path)
    assert [(f.number, f.file) for f in source] == [(1, "a.jpg"), (2, "b.png"), (3, "c.png")]
    assert source.info.width == 30


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda d: d / "missing.mp4", "no such file"),
        (lambda d: _write(d / "empty.mp4", b""), "empty"),
        (lambda d: _write(d / "notes.mp4", b"hello, this is text, not a video\n" * 50), "decode"),
        (lambda d: _truncated(d), "decode"),
        (lambda d: _mkdir(d / "nothing"), "no images"),
        (lambda d: _write(d / "broken.jpg", b"\xff\xd8\xff garbage"), "not an image"),
    ],
)
def test_bad_inputs_raise_a_named_reason(tmp_path: Path, make, reason: str) -> None:  # type: ignore[no-untyped-def]
    path = make(tmp_path)
    with pytest.raises(SourceError) as info:
        list(open_source(path))
    assert str(path) in str(info.value)
    assert reason in info.value.reason


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def _mkdir(path: Path) -> Path:
    path.mkdir()
    return path


def _truncated(d: Path) -> Path:
    data = (VIDEOS / "single_face.mp4").read_bytes()
    return _write(d / "truncated.mp4", data[: len(data) // 3])


def test_a_copy_with_another_extension_still_reads(tmp_path: Path) -> None:
    copy = tmp_path / "clip.bin"
    shutil.copy(VIDEOS / "single_face.mp4", copy)
    assert sum(1 for _ in open_source(copy)) == 72


def test_a_corrupt_frame_mid_video_is_counted_and_skipped(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (160, 120))
    rng = np.random.default_rng(0)
    for _ in range(30):
        writer.write(rng.integers(0, 255, (120, 160, 3), dtype=np.uint8))
    writer.release()
    data = bytearray(path.read_bytes())
    starts = [i for i in range(len(data) - 1) if data[i] == 0xFF and data[i + 1] == 0xD8]  # JPEG SOI
    assert len(starts) == 30
    data[starts[15] : starts[15] + 2000] = bytes(2000)  # frame 16 loses its JPEG header
    path.write_bytes(bytes(data))
    source = open_source(path)
    assert [f.number for f in source] == list(range(1, 30))
    assert source.decode_errors == 1


def test_a_container_announcing_more_frames_than_it_holds_is_not_an_error() -> None:
    source = open_source(VIDEOS / "no_face.mp4")  # announces 98 frames, holds 95
    assert source.info.frames == 98
    assert sum(1 for _ in source) == 95
    assert source.decode_errors == 0
