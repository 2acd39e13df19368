"""The two model interfaces the engine depends on; tests pass fakes that follow them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
import numpy.typing as npt

from app.pipeline.types import FaceBox, Image


class FaceDetector(Protocol):
    """What the engine needs of a detector. Two methods are optional, used when a detector has
    them (YuNet does): ``detect_far(image)``, the frame searched for small far faces at once, and
    ``detect_near(image, expected)``, faces around a box where a tracked face is expected."""

    name: str

    def detect(self, image: Image) -> list[FaceBox]:
        """Faces in a BGR image, boxes in that image's pixel coordinates."""
        ...


class EmotionClassifier(Protocol):
    name: str
    labels: tuple[str, ...]
    #: Offline, the engine hands the classifier crops in batches of exactly this many (carried
    #: across frames; only a stream's last batch is smaller).
    batch_size: int

    def predict(self, crops: Sequence[Image]) -> npt.NDArray[np.float32]:
        """Probabilities (n, len(labels)) for n grayscale face crops of any size."""
        ...
