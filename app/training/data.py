"""Labelled face folders: DIR/<label>/*.jpg, with labels from the engine's seven."""

from __future__ import annotations

import csv
import hashlib
import re
import shutil
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.sources import IMAGE_SUFFIXES
from app.pipeline.types import EMOTIONS, Image

#: names other datasets use for the engine's labels (faces-dev, FER2013, AffectNet, RAF-DB, ...)
ALIASES = {
    "anger": "angry",
    "angry": "angry",
    "disgust": "disgust",
    "disgusted": "disgust",
    "fear": "fear",
    "fearful": "fear",
    "scared": "fear",
    "happiness": "happy",
    "happy": "happy",
    "joy": "happy",
    "sadness": "sad",
    "sad": "sad",
    "surprise": "surprise",
    "surprised": "surprise",
    "neutral": "neutral",
}


class DatasetError(Exception):
    """A dataset the tools cannot use; the message says what and how to fix it."""


@dataclass(frozen=True)
class Sample:
    path: Path
    label: str

    @property
    def group(self) -> str:
        """Who or what the image shows: ``George_W_Bush_0503.jpg`` -> ``George_W_Bush``; a crop
        ``visit_000123_1.jpg`` -> ``visit``. Splits keep a group on one side, so a person seen in
        training is never used to validate."""
        return re.sub(r"([_-]\d+)+$", "", self.path.stem) or self.path.stem


@dataclass
class Folder:
    root: Path
    samples: list[Sample]
    skipped: list[str] = field(default_factory=list)

    @property
    def labels(self) -> tuple[str, ...]:
        present = {s.label for s in self.samples}
        return tuple(e for e in EMOTIONS if e in present)

    def counts(self) -> dict[str, int]:
        c = Counter(s.label for s in self.samples)
        return {label: c[label] for label in self.labels}


def canonical_label(name: str) -> str | None:
    return ALIASES.get(name.strip().lower())


def read_folder(root: Path) -> Folder:
    if not root.is_dir():
        raise DatasetError(f"{root}: no such folder (expected {root}/<label>/*.jpg)")
    samples, problems = [], []
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        label = canonical_label(sub.name)
        if label is None:
            raise DatasetError(f"{sub}: {sub.name!r} is not an emotion label; use one of {', '.join(EMOTIONS)}")
        files = sorted(p for p in sub.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            problems.append(f"class {label!r} ({sub}) has no images; add some or remove the folder")
        samples += [Sample(f, label) for f in files]
    if problems:
        raise DatasetError("; ".join(problems))
    if not samples:
        raise DatasetError(f"{root}: no labelled images (expected {root}/<label>/*.jpg)")
    return Folder(root, samples)


def split(samples: list[Sample], val_fraction: float, seed: int = 0) -> tuple[list[Sample], list[Sample]]:
    """A deterministic split by group (identity), about ``val_fraction`` of the groups in validation."""
    if not 0.0 < val_fraction < 1.0:
        raise DatasetError(f"the validation split must be between 0 and 1, got {val_fraction}")
    train, val = [], []
    for s in samples:
        h = int(hashlib.sha1(f"{seed}:{s.group}".encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
        (val if h < val_fraction else train).append(s)
    return train, val


def read_image(path: Path) -> Image | None:
    return cv2.imread(str(path), cv2.IMREAD_COLOR)


def read_labels_csv(labels_csv: Path, images: Path) -> tuple[list[Sample], list[str]]:
    """Samples of an image,emotion CSV (labels mapped to the engine's), and what was skipped and why."""
    if not labels_csv.is_file():
        raise DatasetError(f"{labels_csv}: no such labels file")
    if not images.is_dir():
        raise DatasetError(f"{images}: no such image folder")
    with labels_csv.open(newline="", encoding="utf-8-sig") as f:
        rows = list(csv.DictReader(f))
    if not rows or not {"image", "emotion"} <= {k.strip().lower() for k in rows[0]}:
        raise DatasetError(f"{labels_csv}: needs the columns image,emotion")
    samples, skipped = [], []
    for i, row in enumerate(rows, start=2):
        row = {k.strip().lower(): (v or "").strip() for k, v in row.items()}
        label = canonical_label(row["emotion"])
        src = images / row["image"]
        if label is None:
            skipped.append(f"row {i}: {row['image']}: label {row['emotion']!r} has no model label")
        elif not src.is_file():
            skipped.append(f"row {i}: {row['image']}: no such image in {images}")
        else:
            samples.append(Sample(src, label))
    if not samples:
        raise DatasetError(f"{labels_csv}: no usable row ({len(skipped)} skipped)")
    return samples, skipped


def import_labels(labels_csv: Path, images: Path, out: Path) -> tuple[Counter[str], list[str]]:
    """image,emotion CSV -> out/<label>/ (copies). Returns the counts and what was skipped, and why."""
    samples, skipped = read_labels_csv(labels_csv, images)
    tmp = out.with_name(f".{out.name}.partial")  # nothing half-written: build aside, then move
    shutil.rmtree(tmp, ignore_errors=True)
    for s in samples:
        (tmp / s.label).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(s.path, tmp / s.label / s.path.name)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    return Counter(s.label for s in samples), skipped


def thumbnail(image: Image) -> np.ndarray:
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    return cv2.resize(gray, (24, 24), interpolation=cv2.INTER_AREA).astype(np.float32)


def sample_grid(folder: Folder, path: Path, per_class: int = 8) -> None:
    """A PNG with a row of sample faces per class."""
    cell = 72
    labels = folder.labels
    grid = np.full((len(labels) * cell, (per_class + 2) * cell, 3), 255, np.uint8)
    for r, label in enumerate(labels):
        cv2.putText(
            grid, label, (4, r * cell + cell // 2 + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (30, 30, 30), 1, cv2.LINE_AA
        )
        items = [s for s in folder.samples if s.label == label][:per_class]
        for c, s in enumerate(items):
            img = read_image(s.path)
            if img is None:
                continue
            grid[r * cell : (r + 1) * cell, (c + 2) * cell : (c + 3) * cell] = cv2.resize(img, (cell, cell))
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), grid)
