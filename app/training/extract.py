"""The paper's automatic labelling: every face of videos where everybody shows one emotion."""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_face
from app.pipeline.detect import make_detector
from app.pipeline.sources import open_source
from app.pipeline.track import IoUTracker
from app.training.data import DatasetError, canonical_label, thumbnail


@dataclass(frozen=True)
class ExtractReport:
    saved: int
    duplicates: int
    too_small: int
    frames: int


def extract_faces(
    videos: Sequence[Path],
    *,
    label: str,
    out: Path,
    min_face_px: int = 48,
    dedup_threshold: float = 6.0,
    progress: Callable[[int], None] | None = None,
) -> ExtractReport:
    """Save each face crop to ``out/<label>/``, skipping crops too small or nearly identical to the
    previous crop of the same face track (mean absolute difference of 24x24 thumbnails below
    ``dedup_threshold`` grey levels)."""
    canonical = canonical_label(label)
    if canonical is None:
        raise DatasetError(f"label {label!r} is not an emotion label")
    config = PipelineConfig(min_face_px=min_face_px)
    detector = make_detector(config)
    target = out / canonical
    tmp = out / f".{canonical}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    saved = duplicates = small = frames = 0
    try:
        for video in videos:
            tracker = IoUTracker()
            last: dict[int, np.ndarray] = {}
            for frame in open_source(video):
                frames += 1
                boxes = list(detector.detect(frame.image))
                ids = tracker.update(frame.number, boxes)
                for box, track in zip(boxes, ids, strict=True):
                    if min(box.w, box.h) < min_face_px:
                        small += 1
                        continue
                    crop = crop_face(frame.image, box, config.crop_margin)
                    thumb = thumbnail(crop)
                    if track in last and float(np.abs(thumb - last[track]).mean()) < dedup_threshold:
                        duplicates += 1
                        continue
                    last[track] = thumb
                    cv2.imwrite(str(tmp / f"{video.stem}_{frame.number:06d}_{track}.jpg"), crop)
                    saved += 1
                if progress is not None:
                    progress(frames)
        target.mkdir(parents=True, exist_ok=True)
        for f in tmp.iterdir():
            f.rename(target / f.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return ExtractReport(saved, duplicates, small, frames)
