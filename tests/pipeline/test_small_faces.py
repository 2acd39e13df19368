"""Faces 24-30 px tall, as a robot sees a group from across a hall, are found by default."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from tests.conftest import VIDEOS

GROUP_PHOTO_FACE_PX = 118  # median face height in multi_face.jpg (five people)


@pytest.mark.parametrize("face_px", [24, 27, 30])
def test_the_default_detector_finds_faces_of_24_to_30_px(shared: Path, face_px: int) -> None:
    photo = cv2.imread(str(VIDEOS / "multi_face.jpg"))
    assert photo is not None, "multi_face.jpg is missing from the shared videos folder"
    scale = face_px / GROUP_PHOTO_FACE_PX
    small = cv2.resize(photo, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    frame = np.full((480, 640, 3), 120, np.uint8)  # the robot camera's 640x480 frame
    h, w = small.shape[:2]
    frame[100 : 100 + h, 100 : 100 + w] = small
    faces = make_detector(PipelineConfig()).detect(frame)
    assert len(faces) >= 4, f"{len(faces)} of 5 faces of {face_px} px found"


def group_at(face_px: float) -> np.ndarray:
    photo = cv2.imread(str(VIDEOS / "multi_face.jpg"))
    assert photo is not None, "multi_face.jpg is missing from the shared videos folder"
    scale = face_px / GROUP_PHOTO_FACE_PX
    small = cv2.resize(photo, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    blurred = cv2.GaussianBlur(small, (0, 0), 0.8)  # a far group through a robot's lens
    frame = np.full((480, 640, 3), 120, np.uint8)
    h, w = blurred.shape[:2]
    frame[100 : 100 + h, 100 : 100 + w] = blurred
    return frame


@pytest.mark.parametrize("face_px", [18, 20, 22, 24])
def test_the_far_face_search_only_adds_faces(shared: Path, face_px: int) -> None:
    frame = group_at(face_px)
    plain = make_detector(PipelineConfig(far_search_scale=0.0)).detect(frame)
    searched = make_detector(PipelineConfig()).detect(frame)
    assert len(searched) >= len(plain), (face_px, len(plain), len(searched))
    assert all(any(b == s for s in searched) for b in plain)  # the first pass's faces are all kept
    assert len(searched) <= 5 and all(b.h < 2 * face_px for b in searched)  # five people, no big false face
