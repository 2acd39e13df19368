"""Fakes that follow the detector and classifier protocols, for tests without model weights."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from app.pipeline.types import EMOTIONS, FaceBox, Image


def one_hot(label: str, confidence: float = 0.9) -> tuple[float, ...]:
    rest = (1.0 - confidence) / (len(EMOTIONS) - 1)
    return tuple(confidence if e == label else rest for e in EMOTIONS)


class ScriptedDetector:
    """Returns the boxes scripted for each call, in call order (one call per frame), or, given
    the frames' images, the boxes scripted for the image it is given (frames may be skipped)."""

    name = "scripted"

    def __init__(self, per_frame: Sequence[Sequence[FaceBox]], images: Sequence[Image] | None = None) -> None:
        self.per_frame = list(per_frame)
        self.index = None if images is None else {id(image): i for i, image in enumerate(images)}
        self.calls = 0

    def detect(self, image: Image) -> list[FaceBox]:
        i = self.calls if self.index is None else self.index[id(image)]
        boxes = list(self.per_frame[i]) if i < len(self.per_frame) else []
        self.calls += 1
        return boxes


class LookingDetector(ScriptedDetector):
    """A ScriptedDetector with a second look (``detect_near``): it answers with the boxes of
    ``near`` scripted for the image, and keeps each expected box it was asked about."""

    def __init__(
        self, per_frame: Sequence[Sequence[FaceBox]], images: Sequence[Image], near: dict[int, list[FaceBox]]
    ) -> None:
        super().__init__(per_frame, images)
        self.near = near
        self.asked: list[tuple[int, FaceBox]] = []

    def detect_near(self, image: Image, expected: FaceBox) -> list[FaceBox]:
        assert self.index is not None
        i = self.index[id(image)]
        self.asked.append((i, expected))
        return list(self.near.get(i, []))


class BrightnessClassifier:
    """Labels a crop from its mean brightness: the fake videos paint each face's emotion as a grey level."""

    name = "brightness"
    labels = EMOTIONS

    def __init__(self, rule: Callable[[float], str] | None = None, batch_size: int = 4) -> None:
        self.batch_size = batch_size
        self.rule = rule or (lambda mean: "happy" if mean > 170 else ("sad" if mean < 85 else "neutral"))
        self.batches: list[int] = []

    def predict(self, crops: Sequence[Image]) -> np.ndarray:
        self.batches.append(len(crops))
        return np.asarray([one_hot(self.rule(float(c.mean()))) for c in crops], dtype=np.float32).reshape(
            len(crops), len(EMOTIONS)
        )
