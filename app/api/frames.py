"""One frame of a stored recording as a JPEG, with its faces drawn (the frame inspector)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2

from app.pipeline.render import annotate
from app.pipeline.types import FrameResult, Scene, Valence


def read_frame(path: Path, number: int) -> Any:
    """Frame ``number`` (1-based) of a video file, or an image of a folder recording, or None."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return None
        cap.set(cv2.CAP_PROP_POS_FRAMES, number - 1)
        ok, image = cap.read()
        return image if ok else None
    finally:
        cap.release()


def frame_jpeg(path: Path, number: int, result: FrameResult, scene: Any | None, *, boxes: bool = True) -> bytes | None:
    image = read_frame(path, number)
    if image is None:
        return None
    if boxes:
        sc = None
        if scene is not None:
            emotion = Valence(scene.emotion) if scene.emotion else None
            sc = Scene(scene.number, scene.start_frame, scene.end_frame, emotion, scene.key_frame)
        image = annotate(image, result, sc)
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
    return data.tobytes() if ok else None
