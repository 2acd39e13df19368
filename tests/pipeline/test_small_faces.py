"""Faces 24-30 px tall, as a robot sees a group from across a hall, are found by default."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.types import FaceBox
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


@pytest.mark.parametrize("face_px", [24, 40, 60])
def test_a_second_look_finds_each_face_where_it_is_expected_in_frame_coordinates(shared: Path, face_px: int) -> None:
    photo = cv2.imread(str(VIDEOS / "multi_face.jpg"))
    assert photo is not None
    scale = face_px / GROUP_PHOTO_FACE_PX
    small = cv2.resize(photo, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    frame = np.full((480, 640, 3), 120, np.uint8)
    h, w = small.shape[:2]
    frame[60 : 60 + h, 30 : 30 + w] = small  # a face may sit near the frame's edge
    detector = make_detector(PipelineConfig())
    faces = detector.detect(frame)
    assert len(faces) >= 4
    for face in faces:
        expected = FaceBox(face.x + 0.2 * face.w, face.y - 0.1 * face.h, face.w, face.h, 1.0)  # a track's guess, off
        again = [b for b in detector.detect_near(frame, expected) if b.same_face(face)]
        assert len(again) == 1, (face, again)
        b = again[0]
        assert abs(b.x - face.x) < 0.15 * face.h and abs(b.y - face.y) < 0.15 * face.h, (b, face)
        assert abs(b.h - face.h) < 0.15 * face.h, (b, face)
    empty = FaceBox(560.0, 400.0, face_px, face_px, 1.0)  # plain background: nothing there
    assert detector.detect_near(frame, empty) == []
    assert make_detector(PipelineConfig(track_look_px=0)).detect_near(frame, faces[0]) == []


def test_recordings_search_far_faces_wider_than_a_live_stream_and_the_paper_not_at_all() -> None:
    default = PipelineConfig.for_method("default")
    assert default.far_search_scale == 2.0 and default.for_live().far_search_scale == 1.5
    assert PipelineConfig.for_method("default", far_search_scale=1.2).for_live().far_search_scale == 1.2
    assert PipelineConfig.for_method("paper").for_live().far_search_scale == 0.0
    assert default.for_live().for_live() == default.for_live()


@pytest.mark.parametrize("face_px", [20, 24])
def test_the_far_search_around_tracked_faces_finds_what_the_whole_frame_search_finds(
    shared: Path, face_px: int
) -> None:
    """Between whole-frame far searches only the regions around the tracks' small faces are
    searched scaled up (schedule.far_regions): there it finds the same faces, in frame pixels."""
    from app.pipeline.schedule import far_regions

    frame = group_at(face_px)
    detector = make_detector(PipelineConfig())
    whole = detector.detect_far(frame)  # type: ignore[attr-defined]
    assert len(whole) >= 3
    shifted = [FaceBox(b.x + 3, b.y - 2, b.w, b.h, b.score) for b in whole]  # a track's prediction is off a little
    regions = far_regions(shifted, 640, 480, 1.5, below_px=40)
    assert sum(r.area for r in regions) < 640 * 480 / 3  # a fraction of the frame
    found = detector.detect_regions(frame, regions)  # type: ignore[attr-defined]

    def same(a: FaceBox, b: FaceBox) -> bool:
        return abs(a.x - b.x) < 0.3 * a.h and abs(a.y - b.y) < 0.3 * a.h and abs(a.h - b.h) < 0.3 * a.h

    kept = [w for w in whole if any(same(w, b) for b in found)]
    assert len(kept) >= len(whole) - 1  # the faces found on the whole frame, found again in place
    assert len(found) <= 5 and all(b.h < 2 * face_px for b in found)  # five people, no big false face


def test_between_whole_frame_searches_a_weakly_found_far_group_is_searched_around(shared: Path) -> None:
    """A far face found weakly by a whole-frame far search starts no track; the frames until the
    next whole-frame search look for it again around where it was (schedule.far_targets) instead
    of not at all."""
    from app.pipeline.analyzer import FrameAnalyzer
    from app.pipeline.types import Frame

    frame = group_at(20)
    # no face starts a track (every face found is as weak as a far one often is); every frame detected
    config = PipelineConfig.for_method("default", far_frame_per_s=7.5, track_high_score=1.01, max_detects_per_s=0)
    detector = make_detector(config)
    plain = detector.detect_plain(frame)  # type: ignore[attr-defined]
    analyzer = FrameAnalyzer(config, detector, classifier=None, fps=30.0)  # type: ignore[arg-type]
    found = [analyzer.detect([Frame(n, frame, (n - 1) / 30)]).per_frame[0].boxes for n in (1, 2, 3)]
    assert len(found[0]) > len(plain)  # the whole frame, scaled up, finds faces the plain pass misses
    for later in found[1:]:  # not due for the whole frame again (7.5 a second at 30 fps)
        assert len(later) >= len(found[0]) > len(plain)
        assert all(b.h < 40 for b in later)
