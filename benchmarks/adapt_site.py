"""The site the adaptation benchmark plays: held-out people's photos seen under one site's light.

Photos: faces-dev and faces-extra (7 labels; contempt left out), each with its identity (the split
of benchmarks/finetune.py keeps a person on one side). The *site* is the held-out people, each
photo seen as this site's camera would see it: a warm dim light (tungsten, low contrast), sensor
noise, a face 24-120 px tall (log-uniform) and JPEG compression. Readings of a parent model on
every photo are cached (``--cache``, default /work/cache-adapt when it exists, else benchmarks/out).
"""

from __future__ import annotations

import csv
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.types import Image
from app.training.anchors import face_boxes, photo_crop, read_crops
from app.training.data import read_image
from benchmarks.accuracy import held_out
from benchmarks.shared import faces_dev
from benchmarks.synth import FACES_DEV_LABELS, Person, identity

#: face heights of the site (px, log-uniform between the two)
SITE_FACE_PX = (24.0, 120.0)
CONDITIONS = ("plain", "site")


@dataclass(frozen=True)
class Photo:
    path: Path
    label: str
    person: str
    held_out: bool


def photos(faces: Path | None = None) -> list[Photo]:
    """faces-dev, then faces-extra beside it (when present), in labels.csv order."""
    first = faces or faces_dev()
    out: list[Photo] = []
    for folder in (first, first.parent / "faces-extra"):
        if not (folder / "labels.csv").is_file():
            continue
        with (folder / "labels.csv").open() as f:
            rows = [r for r in csv.DictReader(f) if r["emotion"].strip().lower() in FACES_DEV_LABELS]
        people = [
            Person(np.empty((0, 0, 3), np.uint8), FACES_DEV_LABELS[r["emotion"].strip().lower()], r["image"])
            for r in rows
        ]
        kept = {p.file for p in held_out(people)}
        out += [Photo(folder / "images" / p.file, p.label, identity(p.file), p.file in kept) for p in people]
    return out


def site_height(index: int) -> float:
    """The face height (px) photo ``index`` is seen with at the site."""
    lo, hi = np.log(SITE_FACE_PX[0]), np.log(SITE_FACE_PX[1])
    return float(np.exp(np.random.default_rng(10_000 + index).uniform(lo, hi)))


def site_view(crop: Image, index: int, box_h: float) -> Image:
    """A crop as the site's camera sees it: warm dim light, low contrast, noise, small, JPEG."""
    rng = np.random.default_rng(index)
    x = crop.astype(np.float32)
    x = 40.0 + 0.55 * x  # dim and flat: the room is lit by warm spots, faces in half-shadow
    x *= np.asarray([0.70, 0.95, 1.20], np.float32)  # B, G, R: tungsten
    scale = site_height(index) / max(box_h, 1.0)
    if scale < 1.0:
        x = cv2.resize(x, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    x += rng.normal(0.0, 7.0, x.shape).astype(np.float32)
    small = np.clip(x, 0, 255).astype(np.uint8)
    ok, jpg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 55])
    return cv2.imdecode(jpg, cv2.IMREAD_COLOR) if ok else small


def _key(items: list[str]) -> str:
    return hashlib.sha1("\n".join(items).encode()).hexdigest()[:12]


def cached_boxes(all_photos: list[Photo], cache: Path, log: Callable[[str], None]) -> npt.NDArray[np.int32]:
    path = cache / f"boxes-{_key([str(p.path) for p in all_photos])}.npy"
    if path.is_file():
        return np.load(path)
    t0 = time.perf_counter()
    boxes = face_boxes([p.path for p in all_photos], progress=lambda i: log(f"  detected {i}/{len(all_photos)}"))
    log(f"detected faces in {len(all_photos)} photos in {time.perf_counter() - t0:.0f} s")
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path, boxes)
    return boxes


def crop_reader(
    all_photos: list[Photo], boxes: npt.NDArray[np.int32], condition: str, rows: list[int]
) -> Callable[[int], Image | None]:
    """``crops(i)``: the crop of photo ``rows[i]`` under ``condition``."""
    margin = PipelineConfig().crop_margin

    def crop(i: int) -> Image | None:
        k = rows[i]
        image = read_image(all_photos[k].path)
        if image is None:
            return None
        c = photo_crop(image, boxes[k], margin)
        if condition == "site":
            box_h = float(boxes[k][3]) if boxes[k][3] > 0 else float(image.shape[0])
            return site_view(c, k, box_h)
        return c

    return crop


def cached_readings(
    parent: str,
    condition: str,
    all_photos: list[Photo],
    rows: list[int],
    cache: Path,
    log: Callable[[str], None],
) -> npt.NDArray[np.float32]:
    """(len(rows), 7) log-probabilities of ``parent`` on photos ``rows`` under ``condition``."""
    boxes = cached_boxes(all_photos, cache, log)
    key = _key([parent, condition] + [str(all_photos[k].path) for k in rows])
    path = cache / f"logp-{parent.replace('+', '_')}-{condition}-{key}.npy"
    if path.is_file():
        return np.load(path)
    classifier = make_classifier(parent)
    t0, c0 = time.perf_counter(), time.process_time()
    logp = read_crops(
        classifier,
        crop_reader(all_photos, boxes, condition, rows),
        len(rows),
        progress=lambda i: log(f"  {parent} {condition}: {i}/{len(rows)}"),
    )
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    log(
        f"read {len(rows)} {condition} crops with {parent} in {wall:.0f} s "
        f"({cpu / max(len(rows), 1) * 1000:.0f} CPU-ms a crop)"
    )
    np.save(path, logp)
    (path.with_suffix(".json")).write_text(
        json.dumps({"parent": parent, "condition": condition, "n": len(rows), "wall_s": wall, "cpu_s": cpu})
    )
    return logp


# --- walkthroughs: the robot's videos of held-out people as the site ---------------------------


@dataclass(frozen=True)
class WalkFace:
    """One visible face of a walkthrough frame, as the analyser would crop it."""

    video: int
    frame: int
    time_s: float
    track: str  # "<person>/<identity>": a face track showing one person
    identity: str
    label: str
    box: tuple[int, int, int, int]


def walk_faces(n_videos: int, out: Path, *, every: int = 3, min_px: int = 16) -> tuple[list[WalkFace], list[Path]]:
    """The visible faces of every ``every``-th frame of ``n_videos`` walkthroughs of held-out people
    (benchmarks/accuracy.py makes them once and reuses them)."""
    from benchmarks.accuracy import walkthroughs
    from benchmarks.synth import load_people

    walks = walkthroughs(held_out(load_people(faces_dev())), n_videos, out, prefix="adapt_walk")
    faces = []
    for v, walk in enumerate(walks):
        for frame in walk.frames[::every]:
            for f in frame.faces:
                if f.visible and min(f.w, f.h) >= min_px:
                    box = (int(f.x), int(f.y), int(round(f.w)), int(round(f.h)))
                    faces.append(
                        WalkFace(v, frame.number, frame.time_s, f"{f.person}/{f.identity}", f.identity, f.label, box)
                    )
    return faces, [w.path for w in walks]


def cached_walk_readings(
    parent: str, faces: list[WalkFace], videos: list[Path], cache: Path, log: Callable[[str], None]
) -> npt.NDArray[np.float32]:
    """(len(faces), 7) log-probabilities of ``parent`` on the walkthrough faces, cropped as the
    analyser crops video frames (no margin)."""
    from app.pipeline.crops import crop_face
    from app.pipeline.sources import open_source
    from app.pipeline.types import FaceBox

    key = _key([parent, *(f"{v}" for v in videos), *(f"{f.video}:{f.frame}:{f.box}" for f in faces)])
    path = cache / f"walk-logp-{parent.replace('+', '_')}-{key}.npy"
    if path.is_file():
        return np.load(path)
    margin = PipelineConfig().frame_crop_margin
    wanted: dict[tuple[int, int], list[int]] = {}
    for i, f in enumerate(faces):
        wanted.setdefault((f.video, f.frame), []).append(i)
    crops: dict[int, Image] = {}
    for v, video in enumerate(videos):
        for frame in open_source(video):
            for i in wanted.get((v, frame.number), []):
                x, y, w, h = faces[i].box
                crops[i] = crop_face(frame.image, FaceBox(float(x), float(y), float(w), float(h), 1.0), margin).copy()
        log(f"  cropped the faces of {video.name}")
    logp = read_crops(make_classifier(parent), lambda i: crops.get(i), len(faces))
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path, logp)
    return logp
