"""Visitors' faces out of the pictures: every detected face blurred beyond recognition."""

from __future__ import annotations

import functools
import threading
from collections.abc import Iterable

import cv2

from app.pipeline.detect import YuNetDetector
from app.pipeline.types import FaceBox, Image

#: each side of a face box grows by this fraction of its size (hair, chin, ears)
GROW = 0.15
#: a face is pixelated to at most this many blocks across
BLOCKS = 6


#: the picture itself is searched again at this YuNet score, below the engine's: the engine keeps
#: only the faces it tracks, but a weak, untracked detection is still somebody's face
SEARCH_SCORE = 0.3
SEARCH_MIN_PX = 8
_search_lock = threading.Lock()


@functools.cache
def _searcher() -> YuNetDetector:
    return YuNetDetector(score_threshold=SEARCH_SCORE, max_side=0, min_face_px=SEARCH_MIN_PX)


def faces_in_picture(image: Image) -> list[FaceBox]:
    """Every face YuNet finds in ``image`` at :data:`SEARCH_SCORE` (full resolution; thread-safe)."""
    with _search_lock:  # one OpenCV net, shared by the web process's request threads
        return _searcher().detect(image)


def blur_faces(
    image: Image, boxes: Iterable[FaceBox], *, grow: float = GROW, blocks: int = BLOCKS, search: bool = True
) -> Image:
    """A copy of ``image`` with every box (grown by ``grow``) pixelated to ``blocks`` blocks across:
    no face detector finds a face there, no person recognises one. Boxes partly outside the picture
    are clipped. ``search``: also every face found in the picture itself (:func:`faces_in_picture`),
    so a face the analysis left out (too weak to start a track) is blurred all the same."""
    boxes = list(boxes)
    if search:  # a face already in ``boxes`` is pixelated once: twice, on another grid, smooths it again
        boxes += [f for f in faces_in_picture(image) if not any(_covers(b, f, grow) for b in boxes)]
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


def _covers(box: FaceBox, face: FaceBox, grow: float) -> bool:
    """Whether ``face``'s centre lies in ``box`` grown by ``grow`` (the same face, found twice)."""
    cx, cy = face.x + face.w / 2, face.y + face.h / 2
    return box.x - grow * box.w <= cx <= box.x + box.w * (1 + grow) and box.y - grow * box.h <= cy <= box.y + box.h * (
        1 + grow
    )
