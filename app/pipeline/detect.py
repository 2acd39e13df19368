"""Face detectors: YuNet (default) and Viola-Jones (the paper's), behind one protocol."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.assets import YUNET_MODEL, haar_cascade
from app.pipeline.config import DetectorName, PipelineConfig
from app.pipeline.protocols import FaceDetector
from app.pipeline.schedule import Region
from app.pipeline.types import FaceBox, Image
from app.pipeline.yunet import YuNetSession


def _scale_for(image: Image, max_side: int) -> float:
    side = max(image.shape[:2])
    return 1.0 if max_side <= 0 or side <= max_side else max_side / side


def _clip(x: float, y: float, w: float, h: float, score: float, width: int, height: int) -> FaceBox | None:
    x0, y0 = max(0.0, x), max(0.0, y)
    x1, y1 = min(float(width), x + w), min(float(height), y + h)
    if x1 - x0 < 1 or y1 - y0 < 1:
        return None
    return FaceBox(round(x0, 1), round(y0, 1), round(x1 - x0, 1), round(y1 - y0, 1), round(score, 4))


FAR_BIG_MIN_SCORE = 0.6
#: detect_near: the region searched is this many (scaled) face heights square; scaled at most so much
NEAR_SPAN = 3
NEAR_MAX_SCALE = 3.0
#: OpenCV nets kept (``runtime="opencv"``), one per input size: the frame, its far search, the
#: second look, and the far regions (their sides rounded, schedule.far_regions, so a few recur)
NET_CACHE = 24
#: where YuNet runs: ONNX Runtime (app/pipeline/yunet.py; the same faces in less than half the
#: time) or OpenCV's ``FaceDetectorYN`` (what the engine used before; kept for comparison)
RUNTIMES = ("onnxruntime", "opencv")


class YuNetDetector:
    """YuNet, the ONNX model shipped in the package, on ONNX Runtime (or OpenCV's ``FaceDetectorYN``)."""

    name = "yunet"

    def __init__(
        self,
        model: Path = YUNET_MODEL,
        *,
        score_threshold: float = 0.6,
        nms_threshold: float = 0.3,
        max_side: int = 640,
        min_face_px: int = 0,
        far_scale: float = 0.0,
        far_below_px: int = 40,
        near_px: int = 0,
        runtime: str = "onnxruntime",
        far_threads: int = 0,
    ) -> None:
        if runtime not in RUNTIMES:
            raise ValueError(f"unknown YuNet runtime {runtime!r}: one of {', '.join(RUNTIMES)}")
        self._model = str(model)
        self._thresholds = (score_threshold, nms_threshold)
        self._nets: dict[tuple[int, int], cv2.FaceDetectorYN] = {}  # one per input size (resizing costs)
        self._session = (
            YuNetSession(
                model,
                score_threshold=score_threshold,
                nms_threshold=nms_threshold,
                big_threads=far_threads,
            )
            if runtime == "onnxruntime"
            else None
        )
        self.max_side = max_side
        self.min_face_px = min_face_px
        self.far_scale = far_scale
        self.far_below_px = far_below_px
        self.near_px = near_px

    def detect(self, image: Image) -> list[FaceBox]:
        """Faces at up to ``max_side``; if none found is ``far_below_px`` tall or more (nobody near:
        the robot is far from any group), the frame is searched again scaled up ``far_scale`` times,
        where YuNet finds faces of 20-30 px it misses at their own size; the faces that search
        adds are kept beside the first ones."""
        scale = _scale_for(image, self.max_side)
        boxes = self._detect_at(image, scale)
        if self.far_scale > 1.0 and not any(b.h >= self.far_below_px for b in boxes):
            boxes += [f for f in self._far(image, scale) if not any(f.same_face(b) for b in boxes)]
        return boxes

    def detect_plain(self, image: Image) -> list[FaceBox]:
        """Faces at up to ``max_side`` only: the analyzer decides itself when to search for far
        faces (app/pipeline/schedule.py)."""
        return self._detect_at(image, _scale_for(image, self.max_side))

    def detect_regions(self, image: Image, regions: Sequence[Region]) -> list[FaceBox]:
        """The far-face search on parts of the frame only (each region scaled as the whole frame
        would be, ``far_scale`` times), where the tracks expect small faces: a group's region
        costs a small fraction of the whole frame scaled up. Boxes in ``image`` coordinates."""
        if self.far_scale <= 1.0:
            return []
        scale = _scale_for(image, self.max_side) * self.far_scale
        height, width = image.shape[:2]
        boxes = []
        for r in regions:
            size = (max(1, round(r.w * scale)), max(1, round(r.h * scale)))
            warp = np.array([[scale, 0.0, -scale * r.x], [0.0, scale, -scale * r.y]])
            canvas = cv2.warpAffine(image, warp, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            for b in self._run(canvas):
                box = _clip(r.x + b.x / scale, r.y + b.y / scale, b.w / scale, b.h / scale, b.score, width, height)
                ok = box is not None and min(box.w, box.h) >= self.min_face_px
                if ok and box is not None and (box.h < self.far_below_px or box.score >= FAR_BIG_MIN_SCORE):
                    boxes.append(box)
        return boxes

    def detect_far(self, image: Image) -> list[FaceBox]:
        """Faces on the frame scaled up ``far_scale`` times at once (a tracker that knows small
        faces are about asks for this, so one group is not searched at two scales in turn)."""
        if self.far_scale <= 1.0:
            return self.detect(image)
        return self._far(image, _scale_for(image, self.max_side))

    def detect_near(self, image: Image, expected: FaceBox) -> list[FaceBox]:
        """Faces around where a tracked face is expected: a square of ``NEAR_SPAN`` face heights
        about ``expected``, scaled so that face is ``near_px`` tall (at least its own size, at most
        ``NEAR_MAX_SCALE`` times), on one fixed canvas (one net). Boxes in ``image`` coordinates.
        A face missed on the whole frame is often found so: far faces of 20-30 px are near the
        smallest YuNet finds, and scaled up a small region costs a fraction of a frame."""
        if self.near_px <= 0:
            return []
        scale = min(max(self.near_px / max(expected.h, 1.0), 1.0), NEAR_MAX_SCALE)
        side = NEAR_SPAN * self.near_px
        cx, cy = expected.x + expected.w / 2, expected.y + expected.h / 2
        x0, y0 = cx - side / (2 * scale), cy - side / (2 * scale)
        warp = np.array([[scale, 0.0, -scale * x0], [0.0, scale, -scale * y0]])
        canvas = cv2.warpAffine(image, warp, (side, side), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        height, width = image.shape[:2]
        boxes = []
        for b in self._run(canvas):
            box = _clip(x0 + b.x / scale, y0 + b.y / scale, b.w / scale, b.h / scale, b.score, width, height)
            if box is not None and min(box.w, box.h) >= self.min_face_px:
                boxes.append(box)
        return boxes

    def _far(self, image: Image, scale: float) -> list[FaceBox]:
        """The far-face pass. A face of ``far_below_px`` or more it finds must score 0.6 or more:
        scaled up, YuNet sees weak faces in background texture, and a big one would cut a scene."""
        return [
            b
            for b in self._detect_at(image, scale * self.far_scale)
            if b.h < self.far_below_px or b.score >= FAR_BIG_MIN_SCORE
        ]

    def _detect_at(self, image: Image, scale: float) -> list[FaceBox]:
        height, width = image.shape[:2]
        if scale == 1.0:
            small = image
        else:
            shrink = cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR
            small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=shrink)
        boxes: list[FaceBox] = []
        for b in self._run(small):
            box = _clip(b.x / scale, b.y / scale, b.w / scale, b.h / scale, b.score, width, height)
            if box is not None and min(box.w, box.h) >= self.min_face_px:
                boxes.append(box)
        return boxes

    def _run(self, image: Image) -> list[FaceBox]:
        """YuNet's raw boxes on ``image`` as it is (unclipped, its own pixels)."""
        if self._session is not None:
            return [
                FaceBox(float(r[0]), float(r[1]), float(r[2]), float(r[3]), float(r[14]))
                for r in self._session.run(image)
            ]
        size = (image.shape[1], image.shape[0])
        net = self._nets.get(size)
        if net is None:
            if len(self._nets) >= NET_CACHE:  # the source changed size: forget the old ones
                self._nets.clear()
            net = self._nets[size] = cv2.FaceDetectorYN.create(self._model, "", size, *self._thresholds, 5000)
        _, found = net.detect(image)
        if found is None:
            return []
        return [FaceBox(float(r[0]), float(r[1]), float(r[2]), float(r[3]), float(r[14])) for r in found]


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
        score_threshold=config.score_threshold,
        max_side=config.detect_max_side,
        min_face_px=config.min_face_px,
        far_scale=config.far_search_scale,
        far_below_px=config.far_search_below_px,
        near_px=config.track_look_px,
        runtime=config.detector_runtime,
        far_threads=config.detector_far_threads,
    )
