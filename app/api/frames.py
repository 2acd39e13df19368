"""One frame of a stored recording as a JPEG, with its faces drawn (the frame inspector)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.pipeline.privacy import blur_faces
from app.pipeline.render import annotate
from app.pipeline.types import FaceBox, FrameResult, Scene, Valence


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


def frame_jpeg(
    path: Path, number: int, result: FrameResult | None, scene: Any | None, *, boxes: bool = True, blur: bool = False
) -> bytes | None:
    """The frame as a JPEG, its faces drawn (``boxes``) and/or blurred (``blur``: the privacy setting)."""
    image = read_frame(path, number)
    if image is None:
        return None
    if blur and result is not None:
        image = blur_faces(image, (f.box for f in result.faces))
    if boxes and result is not None:
        sc = None
        if scene is not None:
            emotion = Valence(scene.emotion) if scene.emotion else None
            sc = Scene(scene.number, scene.start_frame, scene.end_frame, emotion, scene.key_frame)
        image = annotate(image, result, sc)
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
    return data.tobytes() if ok else None


#: margin around a person's key face crop, as a share of the box
FACE_CROP_MARGIN = 0.25


def face_jpeg(path: Path, number: int, box: FaceBox, *, blur: bool = False, max_px: int | None = None) -> bytes | None:
    """A person's key face: frame ``number`` cropped to ``box`` (plus a margin), blurred with ``blur``,
    scaled down to at most ``max_px`` a side."""
    image = read_frame(path, number)
    if image is None:
        return None
    if blur:
        image = blur_faces(image, [box])
    h, w = image.shape[:2]
    mx, my = box.w * FACE_CROP_MARGIN, box.h * FACE_CROP_MARGIN
    x0, y0 = max(0, int(box.x - mx)), max(0, int(box.y - my))
    x1, y1 = min(w, int(box.x + box.w + mx) + 1), min(h, int(box.y + box.h + my) + 1)
    if x1 <= x0 or y1 <= y0:
        return None
    crop = image[y0:y1, x0:x1]
    if max_px is not None and max(crop.shape[:2]) > max_px:
        scale = max_px / max(crop.shape[:2])
        size = (max(1, round(crop.shape[1] * scale)), max(1, round(crop.shape[0] * scale)))
        crop = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
    ok, data = cv2.imencode(".jpg", crop, [cv2.IMWRITE_JPEG_QUALITY, 90])
    return data.tobytes() if ok else None


def blurred_jpeg(jpeg: bytes, faces: list[dict[str, Any]]) -> bytes:
    """A live frame as the dashboard's viewers get it with ``blur_faces``: its faces blurred."""
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if image is None or not faces:
        return jpeg if image is not None else b""
    boxes = [FaceBox(f["x"], f["y"], f["w"], f["h"], f.get("score", 1.0)) for f in faces]
    ok, data = cv2.imencode(".jpg", blur_faces(image, boxes), [cv2.IMWRITE_JPEG_QUALITY, 85])
    return data.tobytes() if ok else b""
