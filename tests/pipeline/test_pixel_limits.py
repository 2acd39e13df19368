"""Pixel limits are read from headers before anything is decoded: images, folders, videos, bytes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from app.pipeline.sources import SourceError, decode_image, header_size, open_source
from tests.conftest import VIDEOS
from tests.service.test_hostile import bomb_png


@pytest.fixture(scope="module")
def bomb() -> bytes:
    return bomb_png()


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".webp"])
def test_header_size_of_bytes_and_files(tmp_path: Path, ext: str) -> None:
    ok, data = cv2.imencode(ext, np.zeros((123, 456, 3), np.uint8))
    assert ok
    (tmp_path / f"a{ext}").write_bytes(data.tobytes())
    assert header_size(data.tobytes()) == (456, 123) == header_size(tmp_path / f"a{ext}")


def test_header_size_of_garbage_is_none() -> None:
    assert header_size(b"") is None and header_size(b"\xff\xd8\xff\xe0garbage") is None


def test_a_bomb_as_bytes_is_refused_before_decoding(bomb: bytes) -> None:
    assert header_size(bomb) == (20_000, 20_000)
    with pytest.raises(SourceError, match=r"20000x20000 \(400.0 megapixels\), over the limit of 40 megapixels"):
        decode_image(bomb)


def test_a_bomb_in_an_image_folder_or_alone_is_refused(tmp_path: Path, bomb: bytes) -> None:
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((48, 64, 3), np.uint8))
    (tmp_path / "b.png").write_bytes(bomb)
    source = open_source(tmp_path)
    with pytest.raises(SourceError, match=r"b.png: the picture is 20000x20000"):
        list(source)
    with pytest.raises(SourceError, match="over the limit of 40 megapixels"):
        open_source(tmp_path / "b.png")


def test_a_video_over_the_limit_is_refused_from_its_container(shared: Path) -> None:
    with pytest.raises(SourceError, match=r"640x360 \(0.2 megapixels\), over the limit of 0.1 megapixels"):
        open_source(VIDEOS / "WolfgangLanger_Pexels.mp4", max_pixels=100_000)
    assert open_source(VIDEOS / "WolfgangLanger_Pexels.mp4").info.expected_frames == 472
