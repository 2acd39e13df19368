"""Face crops and the classifier's input preprocessing (numpy only)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import numpy.typing as npt

from app.pipeline.types import FaceBox, Image

INPUT_SIZE = 64


def crop_face(gray: Image, box: FaceBox, margin: float) -> Image:
    """The face box grown by ``margin`` on each side, clipped to the image."""
    height, width = gray.shape[:2]
    dx, dy = box.w * margin, box.h * margin
    x0, y0 = max(0, int(box.x - dx)), max(0, int(box.y - dy))
    x1, y1 = min(width, int(round(box.x + box.w + dx))), min(height, int(round(box.y + box.h + dy)))
    return gray[y0:y1, x0:x1]


def to_input(crops: Sequence[Image], size: int = INPUT_SIZE) -> npt.NDArray[np.float32]:
    """Crops (BGR or grayscale) -> (n, 1, size, size) float32 gray in [-1, 1] (the FER2013 preprocessing)."""
    batch = np.empty((len(crops), 1, size, size), dtype=np.float32)
    for i, crop in enumerate(crops):
        gray = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY) if crop.ndim == 3 else crop
        resized = cv2.resize(gray, (size, size), interpolation=cv2.INTER_AREA)
        batch[i, 0] = resized
    batch *= 2.0 / 255.0
    batch -= 1.0
    return batch


def crop_aligned(
    image: Image, box: FaceBox, eyes: tuple[tuple[float, float], tuple[float, float]], margin: float
) -> Image:
    """The face box grown by ``margin``, rotated about its centre so that the eyes are level.

    ``eyes`` are the two eye centres in image pixels, the one on the image's left first (YuNet's
    first two landmarks). The crop has the size ``crop_face`` gives an unclipped box; pixels from
    outside the image repeat the border.
    """
    (x0, y0), (x1, y1) = eyes
    angle = float(np.degrees(np.arctan2(y1 - y0, x1 - x0)))
    cx, cy = box.x + box.w / 2, box.y + box.h / 2
    out_w, out_h = max(1, int(round(box.w * (1 + 2 * margin)))), max(1, int(round(box.h * (1 + 2 * margin))))
    m = cv2.getRotationMatrix2D((cx, cy), angle, 1.0)
    m[0, 2] += out_w / 2 - cx
    m[1, 2] += out_h / 2 - cy
    return cv2.warpAffine(image, m, (out_w, out_h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
