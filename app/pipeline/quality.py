"""Is a face crop good enough to judge its expression?"""

from __future__ import annotations

import cv2
import numpy as np

from app.pipeline.types import Image

_PROBE = 64


def sharpness(gray_crop: Image) -> float:
    """Variance of the Laplacian of the crop scaled to 64x64: comparable across face sizes."""
    if gray_crop.size == 0:
        return 0.0
    if gray_crop.ndim == 3:
        gray_crop = cv2.cvtColor(gray_crop, cv2.COLOR_BGR2GRAY)
    small = cv2.resize(gray_crop, (_PROBE, _PROBE), interpolation=cv2.INTER_AREA)
    return float(np.var(cv2.Laplacian(small, cv2.CV_32F)))
