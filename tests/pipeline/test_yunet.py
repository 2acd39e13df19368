"""YuNet on ONNX Runtime finds the faces OpenCV's FaceDetectorYN finds, on real frames, at every
size the engine feeds it (the frame, the far search at 2x, a far region, the second look)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.pipeline.assets import DEMO_VIDEO, YUNET_MODEL
from app.pipeline.detect import YuNetDetector
from app.pipeline.schedule import Region
from app.pipeline.types import FaceBox
from app.pipeline.yunet import YuNetSession


def demo_frames(every: int = 12) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(DEMO_VIDEO))
    frames, i = [], 0
    while True:
        ok, image = cap.read()
        if not ok:
            break
        if i % every == 0:
            frames.append(image)
        i += 1
    cap.release()
    assert len(frames) >= 144 // every
    return frames


def opencv_rows(image: np.ndarray, score: float) -> np.ndarray:
    net = cv2.FaceDetectorYN.create(str(YUNET_MODEL), "", (image.shape[1], image.shape[0]), score, 0.3, 5000)
    _, found = net.detect(image)
    return np.empty((0, 15), np.float32) if found is None else found


def in_order(rows: np.ndarray) -> np.ndarray:
    return rows[np.lexsort((rows[:, 1], rows[:, 0]))]


@pytest.mark.parametrize(("scale", "big_threads"), [(1.0, 0), (2.0, 0), (2.0, 2), (0.5, 0), (0.37, 0)])
def test_onnxruntime_gives_opencvs_faces_on_real_frames(scale: float, big_threads: int) -> None:
    session = YuNetSession(YUNET_MODEL, score_threshold=0.4, big_threads=big_threads)
    faces = 0
    for frame in demo_frames():
        image = frame if scale == 1.0 else cv2.resize(frame, None, fx=scale, fy=scale)
        want, got = in_order(opencv_rows(image, 0.4)), in_order(session.run(image))
        assert got.shape == want.shape, f"{len(got)} faces against OpenCV's {len(want)}"
        np.testing.assert_allclose(got, want, atol=0.01)
        faces += len(want)
    if scale >= 1.0:
        assert faces >= 10  # the comparison saw faces, not only empty frames


def test_the_detectors_boxes_are_the_same_on_either_runtime() -> None:
    ort, opencv = (
        YuNetDetector(score_threshold=0.4, far_scale=2.0, near_px=96, runtime=r) for r in ("onnxruntime", "opencv")
    )
    expected = FaceBox(300.0, 200.0, 24.0, 30.0, 0.9)
    for frame in demo_frames(every=24):
        for a, b in (
            (ort.detect(frame), opencv.detect(frame)),
            (ort.detect_far(frame), opencv.detect_far(frame)),
            (
                ort.detect_regions(frame, [Region(160, 96, 256, 192)]),
                opencv.detect_regions(frame, [Region(160, 96, 256, 192)]),
            ),
            (ort.detect_near(frame, expected), opencv.detect_near(frame, expected)),
        ):
            assert len(a) == len(b)
            for x, y in zip(sorted(a, key=lambda f: (f.x, f.y)), sorted(b, key=lambda f: (f.x, f.y)), strict=True):
                assert abs(x.x - y.x) <= 0.11 and abs(x.h - y.h) <= 0.11 and abs(x.score - y.score) <= 1e-3


def test_an_unknown_runtime_is_refused() -> None:
    with pytest.raises(ValueError, match="onnxruntime, opencv"):
        YuNetDetector(runtime="tensorrt")
