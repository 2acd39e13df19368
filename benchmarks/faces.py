"""Classifiers compared on held-out people: photos, and faces in robot-walk video frames.

    python -m benchmarks.faces                                  # the bundled models
    python -m benchmarks.faces --models faceapi my_model.pt     # any names or files
    python -m benchmarks.faces --videos 0                       # photos only (fast)

Part 1, photos: every faces-dev photo of the people held out of all training (the split of
benchmarks/finetune.py: HELD_OUT, SPLIT_SEED), its biggest YuNet face (the whole photo when none
is found), scored 7-class, valence and macro-F1, for each model and each variant: crop margin
(--margins), horizontal-flip test-time augmentation (the mean of the crop's and its mirror's
probabilities) and alignment (the crop rotated so that YuNet's two eye landmarks are level).

Part 2, video: synthetic "robot walks up to a group" videos (benchmarks/synth.py) of held-out
people, each group showing one label, so that every face has a true label. Faces are found by
YuNet at full resolution (no downscaling), no tracking or smoothing, every face read; per-face
scores by face height bin. Then the engine's per-frame valence (benchmarks/accuracy.py walks) for
each model with the default method. Results go to benchmarks/out/faces.json.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.pipeline.assets import YUNET_MODEL
from app.pipeline.classify import TorchEmotionClassifier, make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_aligned, crop_face
from app.pipeline.protocols import EmotionClassifier
from app.pipeline.types import EMOTIONS, FaceBox, Image
from app.training.data import read_image, read_labels_csv, split
from app.training.metrics import score
from benchmarks.finetune import HELD_OUT, SPLIT_SEED
from benchmarks.shared import faces_dev, use_heldout_models

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out"
FACES = faces_dev()
MODELS = ("minixception", "minixception-ft-heldout", "faceapi")
BINS = ((20, 39), (40, 59), (60, 79), (80, 99), (100, 10_000))
#: LFW-style file names (``George_W_Bush_0503``); the others are film stills (``Dwarakish_53``)
LFW_NAME = re.compile(r"_\d{4}$")


@dataclass(frozen=True)
class Found:
    """A detected face: its box and the two eye landmarks (image left first)."""

    box: FaceBox
    eyes: tuple[tuple[float, float], tuple[float, float]]


class LandmarkDetector:
    """YuNet as the engine runs it (same model, threshold, NMS), keeping the eye landmarks."""

    def __init__(self, score_threshold: float = 0.6, min_face_px: int = 0) -> None:
        self._net = cv2.FaceDetectorYN.create(str(YUNET_MODEL), "", (320, 320), score_threshold, 0.3, 5000)
        self._size: tuple[int, int] | None = None
        self.min_face_px = min_face_px

    def detect(self, image: Image) -> list[Found]:
        size = (image.shape[1], image.shape[0])
        if size != self._size:
            self._net.setInputSize(size)
            self._size = size
        _, rows = self._net.detect(image)
        found = []
        for row in [] if rows is None else rows:
            x, y, w, h = (float(v) for v in row[:4])
            x0, y0 = max(0.0, x), max(0.0, y)
            x1, y1 = min(float(size[0]), x + w), min(float(size[1]), y + h)
            if min(x1 - x0, y1 - y0) < max(1, self.min_face_px):
                continue
            eyes = ((float(row[4]), float(row[5])), (float(row[6]), float(row[7])))
            found.append(Found(FaceBox(x0, y0, x1 - x0, y1 - y0, float(row[14])), eyes))
        return found


def cut(image: Image, face: Found | None, margin: float, align: bool) -> Image:
    if face is None:
        return image
    return crop_aligned(image, face.box, face.eyes, margin) if align else crop_face(image, face.box, margin)


def predict(classifier: EmotionClassifier, crops: Sequence[Image], flip: bool) -> np.ndarray:
    if isinstance(classifier, TorchEmotionClassifier):
        classifier.flip = flip
    elif flip:
        raise SystemExit(f"{classifier.name}: flip TTA needs a TorchEmotionClassifier")
    size = max(1, classifier.batch_size)
    parts = [classifier.predict(crops[i : i + size]) for i in range(0, len(crops), size)]
    return np.concatenate(parts) if parts else np.zeros((0, len(EMOTIONS)), np.float32)


def scores_of(truth: Sequence[str], probs: np.ndarray) -> dict[str, float]:
    s = score(list(truth), [EMOTIONS[i] for i in probs.argmax(1)], EMOTIONS)
    return {"n": len(truth), "acc7": s.accuracy, "valence": s.valence_accuracy, "macro_f1": s.macro_f1}


def photos(faces: Path, models: Sequence[str], margins: Sequence[float]) -> dict[str, Any]:
    samples, _ = read_labels_csv(faces / "labels.csv", faces / "images")
    _, test = split(samples, HELD_OUT, SPLIT_SEED)
    detector = LandmarkDetector()
    images, found, truth, lfw = [], [], [], []
    for s in test:
        image = read_image(s.path)
        if image is None:
            continue
        faces_found = detector.detect(image)
        images.append(image)
        found.append(max(faces_found, key=lambda f: f.box.area) if faces_found else None)
        truth.append(s.label)
        lfw.append(bool(LFW_NAME.search(s.path.stem)))
    subsets = {"lfw": np.flatnonzero(lfw), "stills": np.flatnonzero(~np.asarray(lfw))}
    print(
        f"photos: {len(truth)} held-out faces of {len({s.group for s in test})} people "
        f"({sum(f is not None for f in found)} detected; {len(subsets['lfw'])} LFW-style, "
        f"{len(subsets['stills'])} film stills)",
        flush=True,
    )
    rows = []
    for model in models:
        classifier = make_classifier(model)
        for margin in margins:
            for align in (False, True):
                crops = [cut(im, f, margin, align) for im, f in zip(images, found, strict=True)]
                for flip in (False, True):
                    probs = predict(classifier, crops, flip)
                    r: dict[str, Any] = {"model": model, "margin": margin, "align": align, "flip": flip}
                    r |= scores_of(truth, probs)
                    for name, idx in subsets.items():
                        r[name] = scores_of([truth[i] for i in idx], probs[idx])
                    rows.append(r)
                    print(
                        f"  {Path(model).stem:<18} margin {margin:<4} align {align!s:<5} flip {flip!s:<5} "
                        f"7-class {r['acc7']:6.1%}  valence {r['valence']:6.1%}  macro-F1 {r['macro_f1']:.3f}"
                        f"   LFW-style {r['lfw']['acc7']:6.1%} {r['lfw']['valence']:6.1%}"
                        f"   stills {r['stills']['acc7']:6.1%} {r['stills']['valence']:6.1%}",
                        flush=True,
                    )
    return {"faces": len(truth), "detected": sum(f is not None for f in found), "rows": rows}


def _one_label_groups(people: list[Any], n_groups: int, rng: np.random.Generator) -> list[Any]:
    """Groups of 2-4 held-out people who all show one label (labels taking turns)."""
    from benchmarks.synth import Group

    by_label: dict[str, list[Any]] = {}
    for p in people:
        by_label.setdefault(p.label, []).append(p)
    labels = [label for label in EMOTIONS if len(by_label.get(label, [])) >= 2]
    groups = []
    for g in range(n_groups):
        pool = by_label[labels[g % len(labels)]]
        size = min(len(pool), int(rng.integers(2, 5)))
        members = [pool[i] for i in rng.choice(len(pool), size, replace=False)]
        groups.append(Group(tuple(members)))
    return groups


def _frames(path: Path) -> Iterator[Image]:
    capture = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                return
            yield frame
    finally:
        capture.release()


def video_faces(
    faces: Path,
    models: Sequence[str],
    n_videos: int,
    frames_per_group: int,
    margin: float,
    out: Path,
    variants: bool = True,
) -> dict[str, Any]:
    """Per-face scores by face height on walk videos of one-label groups (YuNet at full resolution)."""
    from benchmarks.accuracy import held_out
    from benchmarks.synth import load_people, walk_frames, write_video

    people = held_out(load_people(faces))
    detector = LandmarkDetector(min_face_px=PipelineConfig().min_face_px)
    crops_plain, crops_aligned, heights, truth = [], [], [], []
    for v in range(n_videos):
        groups = _one_label_groups(people, 7, np.random.default_rng(300 + v))
        labels: list[str] = []
        for g in groups:
            labels += [g.people[0].label] * frames_per_group
        path = out / f"faces_walk_{v + 1}_{frames_per_group}f.mp4"
        if not path.is_file():  # the videos are deterministic: made once, then reused
            frames = walk_frames(groups, frames_per_group=frames_per_group, start_px=30, end_px=200, seed=400 + v)
            tmp = path.with_name(f".{path.name}")
            write_video(frames, tmp, 15.0)
            tmp.replace(path)
        for frame, label in zip(_frames(path), labels, strict=True):
            for f in detector.detect(frame):
                crops_plain.append(crop_face(frame, f.box, margin))
                crops_aligned.append(crop_aligned(frame, f.box, f.eyes, margin))
                heights.append(f.box.h)
                truth.append(label)
    print(f"video: {len(truth)} faces in {n_videos} walk videos of held-out people (margin {margin})", flush=True)
    h = np.asarray(heights)
    results: dict[str, Any] = {"faces": len(truth), "bins": [list(b) for b in BINS], "models": {}}
    header = "".join(f"{f'{lo}-{hi}' if hi < 10_000 else f'{lo}+':>16}" for lo, hi in BINS)
    print(f"  {'model':<26}{'all':>13}{header}   (valence / 7-class per face, faces)")
    for model in models:
        classifier = make_classifier(model)
        for variant, crops, flip in (
            ("", crops_plain, False),
            (" +flip", crops_plain, True),
            (" +align", crops_aligned, False),
        )[: 3 if variants else 1]:
            probs = predict(classifier, crops, flip)
            overall = scores_of(truth, probs)
            by_bin = []
            for lo, hi in BINS:
                sel = np.flatnonzero((h >= lo) & (h <= hi))
                by_bin.append(scores_of([truth[i] for i in sel], probs[sel]) if len(sel) else {"n": 0})
            results["models"][f"{model}{variant}"] = {"all": overall, "by_height": by_bin}
            cells = "".join(
                f"{b['valence']:.0%}/{b['acc7']:.0%} ({b['n']})".rjust(16) if b["n"] else "-".rjust(16) for b in by_bin
            )
            print(
                f"  {Path(model).stem + variant:<26}{overall['valence']:>7.1%}/{overall['acc7']:<5.0%}{cells}",
                flush=True,
            )
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=FACES, help="faces-dev: labels.csv and images/")
    parser.add_argument("--models", nargs="+", default=list(MODELS), help="model names or files")
    parser.add_argument("--margins", type=float, nargs="+", default=[0.0, 0.1, 0.2], help="crop margins to try")
    parser.add_argument("--videos", type=int, default=2, help="walk videos (0: photos only)")
    parser.add_argument("--photos", action=argparse.BooleanOptionalAction, default=True, help="part 1")
    parser.add_argument(
        "--video-variants", action=argparse.BooleanOptionalAction, default=True, help="flip and align on video too"
    )
    parser.add_argument("--frames-per-group", type=int, default=60)
    parser.add_argument("--engine", action="store_true", help="also the engine's per-frame valence per model")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    if not (args.faces / "labels.csv").is_file():
        raise SystemExit(f"{args.faces}: no labels.csv; give the faces-dev folder with --faces")
    args.out.mkdir(parents=True, exist_ok=True)
    use_heldout_models()
    t0 = time.monotonic()
    report: dict[str, Any] = {"models": args.models}
    if args.photos:
        report["photos"] = photos(args.faces, args.models, args.margins)
    if args.videos:
        margin = PipelineConfig().crop_margin
        report["video_faces"] = video_faces(
            args.faces, args.models, args.videos, args.frames_per_group, margin, args.out, args.video_variants
        )
        if args.engine:
            from benchmarks.accuracy import walks

            base = PipelineConfig.for_method("default")
            configs = {m: replace(base, model=m) for m in args.models}
            print("engine, default method, per-frame valence on benchmarks/accuracy.py's walk videos:", flush=True)
            report["engine_walks"] = walks(args.faces, args.videos, configs, args.out)
    report["seconds"] = time.monotonic() - t0
    name = "faces.json" if args.photos and args.videos else f"faces_{'photos' if args.photos else 'video'}.json"
    (args.out / name).write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out / name} ({report['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
