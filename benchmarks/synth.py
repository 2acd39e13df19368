"""Synthetic "robot walks up to a group" videos made of the real faces-dev photos.

Each group of 2-4 people starts far away (small faces) and grows as the robot approaches;
then the next group appears small again. Every frame has ground truth: the group's valence
(the predominant valence of its members' labels) and the group (= the true scene).
Camera shake, brightness changes, sensor noise, occasional motion blur and MPEG-4 compression
make the classifier's per-frame answers flicker as they do on a real robot.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.fuse import predominant
from app.pipeline.types import VALENCE_OF, Valence

#: faces-dev label -> model label (contempt has no model label and is left out)
FACES_DEV_LABELS = {
    "anger": "angry",
    "disgust": "disgust",
    "fear": "fear",
    "happiness": "happy",
    "neutral": "neutral",
    "sadness": "sad",
    "surprise": "surprise",
}


@dataclass(frozen=True)
class Person:
    image: np.ndarray  # BGR, square, face centred
    label: str  # model label
    file: str = ""  # the faces-dev file name

    @property
    def valence(self) -> Valence:
        return VALENCE_OF[self.label]


@dataclass(frozen=True)
class Group:
    people: tuple[Person, ...]

    @property
    def valence(self) -> Valence:
        v = predominant([p.valence for p in self.people], polar_weight=1.5)
        assert v is not None
        return v


def load_people(faces_dir: Path, *, limit: int | None = None) -> list[Person]:
    with (faces_dir / "labels.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["emotion"].strip().lower() in FACES_DEV_LABELS]
    people = []
    for row in rows[:limit]:
        image = cv2.imread(str(faces_dir / "images" / row["image"]), cv2.IMREAD_COLOR)
        if image is None:
            continue
        h, w = image.shape[:2]
        side = min(h, w)
        y0, x0 = (h - side) // 2, (w - side) // 2
        label = FACES_DEV_LABELS[row["emotion"].strip().lower()]
        people.append(Person(image[y0 : y0 + side, x0 : x0 + side], label, row["image"]))
    return people


def make_groups(people: list[Person], n_groups: int, rng: np.random.Generator) -> list[Group]:
    """Groups whose members mostly share one valence, the valences taking turns."""
    by_valence: dict[Valence, list[Person]] = {v: [p for p in people if p.valence is v] for v in Valence}
    groups = []
    order = [Valence.POSITIVE, Valence.NEGATIVE, Valence.NEUTRAL]
    for g in range(n_groups):
        target = order[g % 3]
        size = int(rng.integers(2, 5))
        members = [by_valence[target][int(rng.integers(len(by_valence[target])))] for _ in range(size)]
        if size >= 3:  # one bystander of another valence, as in real groups
            other = order[(g + 1) % 3]
            members[-1] = by_valence[other][int(rng.integers(len(by_valence[other])))]
        groups.append(Group(tuple(members)))
    return groups


def _background(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """A muted, cluttered hall: soft colour patches, then frames, shelves and signs with edges."""
    base = rng.integers(40, 200, (height // 40 + 1, width // 40 + 1, 3)).astype(np.uint8)
    bg = cv2.GaussianBlur(cv2.resize(base, (width, height), interpolation=cv2.INTER_CUBIC), (0, 0), 6)
    gray = cv2.cvtColor(cv2.cvtColor(bg, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
    bg = cv2.addWeighted(bg, 0.35, gray, 0.65, 0)
    for _ in range(int(rng.integers(15, 30))):
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        w, h = int(rng.integers(10, 160)), int(rng.integers(10, 120))
        colour = tuple(int(c) for c in rng.integers(20, 235, 3))
        thickness = -1 if rng.random() < 0.5 else int(rng.integers(1, 5))
        cv2.rectangle(bg, (x, y), (x + w, y + h), colour, thickness)
    return cv2.GaussianBlur(bg, (3, 3), 0)


def _paste(frame: np.ndarray, face: np.ndarray, cx: int, cy: int, angle: float) -> None:
    """Paste a square face photo centred at (cx, cy), rotated by ``angle`` degrees (a head tilt)."""
    side = face.shape[0]
    canvas = int(side * 1.42) + 2
    m = cv2.getRotationMatrix2D((side / 2, side / 2), angle, 1.0)
    m[:, 2] += (canvas - side) / 2
    rotated = cv2.warpAffine(face, m, (canvas, canvas))
    mask = cv2.warpAffine(np.full((side, side), 255, np.uint8), m, (canvas, canvas))
    x0, y0 = cx - canvas // 2, cy - canvas // 2
    fx0, fy0 = max(0, -x0), max(0, -y0)
    x0, y0 = max(0, x0), max(0, y0)
    x1, y1 = min(frame.shape[1], x0 + canvas - fx0), min(frame.shape[0], y0 + canvas - fy0)
    if x1 <= x0 or y1 <= y0:
        return
    region = (slice(y0, y1), slice(x0, x1))
    src = (slice(fy0, fy0 + y1 - y0), slice(fx0, fx0 + x1 - x0))
    keep = mask[src] > 127
    frame[region][keep] = rotated[src][keep]


@dataclass(frozen=True)
class TruthFrame:
    number: int
    group: int  # 1-based: the true scene
    valence: Valence


def walk_frames(
    groups: list[Group],
    *,
    frames_per_group: int,
    size: tuple[int, int] = (640, 480),
    start_px: int = 40,
    end_px: int = 170,
    seed: int = 0,
    degrade: bool = True,
    tilt_deg: float = 12.0,
) -> Iterator[tuple[np.ndarray, TruthFrame]]:
    """Frames of the robot walking up to each group in turn, with the ground truth of each."""
    rng = np.random.default_rng(seed)
    width, height = size
    number = 0
    for gi, group in enumerate(groups, start=1):
        bg = _background(width, height, rng)
        n = len(group.people)
        slots = [(k + 0.5) / n for k in range(n)]
        heights = [0.45 + 0.08 * float(rng.standard_normal()) for _ in range(n)]
        tilts = [float(rng.normal(0, tilt_deg)) for _ in range(n)] if degrade else [0.0] * n
        for i in range(frames_per_group):
            number += 1
            t = i / max(1, frames_per_group - 1)
            side = int(start_px + (end_px - start_px) * t)
            frame = bg.copy()
            shake = rng.normal(0, 2.0, 2) if degrade else np.zeros(2)
            for person, sx, sy, tilt in zip(group.people, slots, heights, tilts, strict=True):
                face = cv2.resize(person.image, (side, side), interpolation=cv2.INTER_AREA)
                cx = int(width / 2 + (sx - 0.5) * min(width - side, side * n * 1.3) + shake[0])
                cy = int(height * sy + shake[1])
                wobble = float(rng.normal(0, 2.0)) if degrade else 0.0
                _paste(frame, face, cx, cy, tilt + wobble)
            if degrade:
                frame = _degrade(frame, rng)
            yield frame, TruthFrame(number, gi, group.valence)


def _degrade(frame: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    gain = float(rng.uniform(0.75, 1.2))
    out = cv2.convertScaleAbs(frame, alpha=gain, beta=float(rng.uniform(-15, 15)))
    if rng.random() < 0.15:  # motion blur when the robot turns its head
        k = int(rng.integers(5, 13))
        kernel = np.zeros((k, k), np.float32)
        kernel[k // 2, :] = 1.0 / k
        out = cv2.filter2D(out, -1, kernel)
    noise = rng.normal(0, 6, out.shape).astype(np.int16)
    return np.clip(out.astype(np.int16) + noise, 0, 255).astype(np.uint8)


def write_video(frames: Iterator[tuple[np.ndarray, TruthFrame]], path: Path, fps: float = 30.0) -> list[TruthFrame]:
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = None
    truth = []
    for image, t in frames:
        if writer is None:
            h, w = image.shape[:2]
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
        writer.write(image)
        truth.append(t)
    if writer is not None:
        writer.release()
    return truth


def write_labels(truth: list[TruthFrame], path: Path) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["Frame", "Emotion", "Group"])
        for t in truth:
            w.writerow([t.number, str(t.valence), t.group])
