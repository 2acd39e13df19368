"""Face crops of labelled photos, made the way the engine makes them (detector + margin)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_face
from app.pipeline.detect import make_detector
from app.pipeline.types import Image
from app.training.data import read_image


class FaceCropper:
    """The biggest detected face of a photo with the engine's margin; the whole photo when the
    detector finds none (dataset photos are often tight face crops already)."""

    def __init__(self, config: PipelineConfig | None = None) -> None:
        self.config = config or PipelineConfig()
        self.detector = make_detector(replace(self.config, min_face_px=0))
        self.found = 0  # photos in which the detector found a face

    def crop(self, image: Image) -> Image:
        boxes = self.detector.detect(image)
        if not boxes:
            return image
        self.found += 1
        return crop_face(image, max(boxes, key=lambda b: b.area), self.config.crop_margin)

    def crops(self, paths: Sequence[Path]) -> tuple[list[Image], list[str]]:
        """Crops of the readable images, and the paths that could not be read."""
        out, unreadable = [], []
        for path in paths:
            image = read_image(path)
            if image is None:
                unreadable.append(str(path))
                continue
            out.append(self.crop(image))
        return out, unreadable
