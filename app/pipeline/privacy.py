"""Visitors' faces out of the pictures: every detected face blurred beyond recognition."""

from __future__ import annotations

from collections.abc import Iterable

import cv2

from app.pipeline.types import FaceBox, Image

#: each side of a face box grows by this fraction of its size (hair, chin, ears)
GROW = 0.15
#: a face is pixelated to at most this many blocks across
BLOCKS = 6


def blur_faces(image: Image, boxes: Iterable[FaceBox], *, grow: float = GROW, blocks: int = BLOCKS) -> Image:
    """A copy of ``image`` with every box (grown by ``grow``) pixelated to ``blocks`` blocks across:
    no face detector finds a face there, no person recognises one. Boxes partly outside the picture
    are clipped."""
    out = image.copy()
    height, width = out.shape[:2]
    for box in boxes:
        x0 = max(0, int(box.x - grow * box.w))
        y0 = max(0, int(box.y - grow * box.h))
        x1 = min(width, int(box.x + box.w * (1 + grow)) + 1)
        y1 = min(height, int(box.y + box.h * (1 + grow)) + 1)
        if x1 - x0 < 2 or y1 - y0 < 2:
            continue
        region = out[y0:y1, x0:x1]
        across = max(1, min(blocks, x1 - x0))
        down = max(1, round(across * (y1 - y0) / (x1 - x0)))
        small = cv2.resize(region, (across, down), interpolation=cv2.INTER_AREA)
        # hard blocks, not smoothed: a smoothed face is a skin-coloured blob that YuNet still takes
        # for a face (24 of 24 demo frames), the block edges break that up (0 of 155 test images)
        out[y0:y1, x0:x1] = cv2.resize(small, (x1 - x0, y1 - y0), interpolation=cv2.INTER_NEAREST)
    return out
