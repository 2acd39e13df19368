"""A parent model's readings of labelled photos: the anchors a site adapter is fitted with, and the
readings the adaptation benchmark plays a site with (``scripts/make_anchors.py``, ``benchmarks/adapt.py``).

Photos are cropped as training crops them (the biggest YuNet face with the engine's margin, the
whole photo when none is found); an anchors file holds numbers only, never an image.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from app.pipeline.classify.adapter import log_probs
from app.pipeline.crops import crop_face
from app.pipeline.protocols import EmotionClassifier
from app.pipeline.types import EMOTIONS, FaceBox, Image
from app.training.data import read_image
from app.training.faces import FaceCropper

#: a photo in which the detector found no face (its whole image is the crop)
NO_BOX = (-1, -1, -1, -1)


def face_boxes(paths: Sequence[Path], progress: Callable[[int], None] | None = None) -> npt.NDArray[np.int32]:
    """(n, 4) x, y, w, h of each photo's biggest face (NO_BOX: none found or unreadable)."""
    cropper = FaceCropper()
    out = np.full((len(paths), 4), -1, dtype=np.int32)
    for i, path in enumerate(paths):
        image = read_image(path)
        boxes = cropper.detector.detect(image) if image is not None else []
        if boxes:
            b = max(boxes, key=lambda b: b.area)
            out[i] = (round(b.x), round(b.y), round(b.w), round(b.h))
        if progress is not None and i % 200 == 0:
            progress(i)
    return out


def photo_crop(image: Image, box: Sequence[int], margin: float) -> Image:
    """The crop training makes of a photo, given its detected box."""
    if tuple(box) == NO_BOX:
        return image
    x, y, w, h = (int(v) for v in box)
    return crop_face(image, FaceBox(float(x), float(y), float(w), float(h), 1.0), margin)


def read_crops(
    classifier: EmotionClassifier,
    crops: Callable[[int], Image | None],
    n: int,
    progress: Callable[[int], None] | None = None,
) -> npt.NDArray[np.float32]:
    """(n, 7) log-probabilities of ``classifier`` on crops 0..n-1 (``crops(i)``; None: unreadable, NaN row)."""
    out = np.full((n, len(EMOTIONS)), np.nan, dtype=np.float32)
    size = classifier.batch_size
    batch: list[Image] = []
    rows: list[int] = []

    def flush() -> None:
        if batch:
            out[rows] = log_probs(classifier.predict(batch))
            batch.clear()
            rows.clear()

    for i in range(n):
        crop = crops(i)
        if crop is not None and crop.size:
            batch.append(crop)
            rows.append(i)
        if len(batch) == size:
            flush()
        if progress is not None and i % 200 == 0:
            progress(i)
    flush()
    return out


def write_anchors(path: Path, parent: str, logp: npt.ArrayLike, labels: Sequence[str], note: str) -> None:
    """An anchors file: float16 log-probabilities, uint8 label indices (EMOTIONS order), the parent's name."""
    z = np.asarray(logp, dtype=np.float32)
    keep = np.isfinite(z).all(axis=1)
    label = np.asarray([EMOTIONS.index(label) for label in labels], dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.npz")
    np.savez_compressed(
        tmp, logp=z[keep].astype(np.float16), label=label[keep], parent=np.asarray(parent), note=np.asarray(note)
    )
    tmp.replace(path)
