"""Face detectors: YuNet (default) and Viola-Jones (the paper's), behind one protocol."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from app.pipeline.assets import YUNET_MODEL, haar_cascade
from app.pipeline.config import DetectorName, PipelineConfig
from app.pipeline.protocols import FaceDetector
from app.pipeline.types import FaceBox, Image


def _scale_for(image: Image, max_side: int) -> float:
    side = max(image.shape[:2])
    return 1.0 if max_side <= 0 or side <= max_side else max_side / side


def _clip(x: float, y: float, w: float, h: float, score: float, width: int, height: int) -> FaceBox | None:
    x0, y0 = max(0.0, x), max(0.0, y)
    x1, y1 = min(float(width), x + w), min(float(height), y + h)
    if x1 - x0 < 1 or y1 - y0 < 1:
        return None
    return FaceBox(round(x0, 1), round(y0, 1), round(x1 - x0, 1), round(y1 - y0, 1), round(score, 4))


class YuNetDetector:
    """OpenCV's ``FaceDetectorYN`` with the YuNet ONNX model shipped in the package."""

    name = "yunet"

    def __init__(
        self,
        model: Path = YUNET_MODEL,
        *,
        score_threshold: float = 0.6,
        nms_threshold: float = 0.3,
        max_side: int = 640,
        min_face_px: int = 0,
    ) -> None:
        self._net = cv2.FaceDetectorYN.create(str(model), "", (320, 320), score_threshold, nms_threshold, 5000)
        self._size: tuple[int, int] | None = None
        self.max_side = max_side
        self.min_face_px = min_face_px

    def detect(self, image: Image) -> list[FaceBox]:
        height, width = image.shape[:2]
        scale = _scale_for(image, self.max_side)
        small = image if scale == 1.0 else cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        size = (small.shape[1], small.shape[0])
        if size != self._size:
            self._net.setInputSize(size)
            self._size = size
        _, found = self._net.detect(small)
        boxes: list[FaceBox] = []
        if found is None:
            return boxes
        for row in found:
            x, y, w, h = (float(v) / scale for v in row[:4])
            box = _clip(x, y, w, h, float(row[14]), width, height)
            if box is not None and min(box.w, box.h) >= self.min_face_px:
                boxes.append(box)
        return boxes


class HaarDetector:
    """Viola-Jones with OpenCV's frontal-face cascade, as in the paper.

    A cascade says yes or no, so every face scores 1.0.
    """

    name = "haar"

    def __init__(
        self,
        cascade: Path | None = None,
        *,
        scale_factor: float = 1.1,
        min_neighbors: int = 5,
        min_face_px: int = 20,
        max_side: int = 640,
    ) -> None:
        path = cascade or haar_cascade()
        self._cascade = cv2.CascadeClassifier(str(path))
        if self._cascade.empty():
            raise RuntimeError(f"could not load the Haar cascade {path}")
        self.scale_factor = scale_factor
        self.min_neighbors = min_neighbors
        self.min_face_px = min_face_px
        self.max_side = max_side

    def detect(self, image: Image) -> list[FaceBox]:
        height, width = image.shape[:2]
        scale = _scale_for(image, self.max_side)
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if scale != 1.0:
            gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        gray = cv2.equalizeHist(gray)
        min_side = max(1, int(self.min_face_px * scale))
        found = self._cascade.detectMultiScale(
            gray, scaleFactor=self.scale_factor, minNeighbors=self.min_neighbors, minSize=(min_side, min_side)
        )
        boxes = []
        for x, y, w, h in np.asarray(found).reshape(-1, 4):
            box = _clip(x / scale, y / scale, w / scale, h / scale, 1.0, width, height)
            if box is not None:
                boxes.append(box)
        return boxes


def make_detector(config: PipelineConfig) -> FaceDetector:
    if config.detector is DetectorName.HAAR:
        return HaarDetector(min_face_px=config.min_face_px, max_side=config.detect_max_side)
    return YuNetDetector(
        score_threshold=config.score_threshold, max_side=config.detect_max_side, min_face_px=config.min_face_px
    )
