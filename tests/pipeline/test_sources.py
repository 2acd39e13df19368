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
        (lambda d: _truncated(d), "looks cut short"),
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


def write_images(folder: Path, names: list[str], sizes: list[tuple[int, int]] | None = None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(names):
        w, h = sizes[i] if sizes else (64, 48)
        cv2.imwrite(str(folder / name), np.full((h, w, 3), 40 * (i % 5), np.uint8))


@pytest.mark.parametrize(
    ("names", "sizes", "kind"),
    [
        (["frame_0001.png", "frame_0002.png", "frame_0003.png"], None, "frames"),
        (
            ["f1.jpg", "f2.jpg", "f10.jpg", "f3.jpg", "f4.jpg", "f5.jpg", "f6.jpg", "f7.jpg", "f8.jpg", "f9.jpg"],
            None,
            "frames",
        ),
        (["frame_0001.png", "frame_0002.png", "frame_0004.png"], None, "photos"),  # a gap
        (["a_0001.png", "b_0002.png"], None, "photos"),  # two prefixes
        (["frame_1.png", "frame_2.png"], [(64, 48), (48, 64)], "photos"),  # two sizes
        (["George_W_Bush_0001.png", "Tony_Blair_0001.png", "beach.png"], None, "photos"),
        (["only_0001.png"], None, "photos"),
    ],
)
def test_auto_takes_a_folder_as_frames_only_when_numbered_consecutively_at_one_size(
    tmp_path: Path, names: list[str], sizes: list[tuple[int, int]] | None, kind: str
) -> None:
    write_images(tmp_path / "in", names, sizes)
    assert open_source(tmp_path / "in").info.kind == kind


def test_the_user_says_what_a_folder_is(tmp_path: Path) -> None:
    write_images(tmp_path / "in", ["frame_1.png", "frame_2.png"])
    assert open_source(tmp_path / "in", images="photos").info.kind == "photos"
    write_images(tmp_path / "p", ["a.png", "b.png"])
    assert open_source(tmp_path / "p", images="frames").info.kind == "frames"
    with pytest.raises(ValueError, match="'movie' is not a valid ImageMode"):
        open_source(tmp_path / "p", images="movie")


def test_numbered_frames_come_in_natural_order(tmp_path: Path) -> None:
    names = [f"f{i}.png" for i in (1, 2, 10, 3, 11)]
    write_images(tmp_path / "in", names)
    assert [f.file for f in ImageFolderSource(tmp_path / "in")] == ["f1.png", "f2.png", "f3.png", "f10.png", "f11.png"]


def test_one_image_is_an_image(tmp_path: Path) -> None:
    write_images(tmp_path, ["one.png"])
    assert open_source(tmp_path / "one.png").info.kind == "image"
