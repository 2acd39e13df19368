"""What a robot's camera costs the reading: held-out photos set into video frames, one effect at a time.

    python -m benchmarks.camera                    # the default's held-out twin, every held-out photo
    python -m benchmarks.camera --model faceapi-ft-heldout --limit 200

Each held-out faces-dev photo (the people of benchmarks/finetune.py's split the twins never saw)
is read three ways: as a photo (the detector's biggest face, cropped with the photo margin 0.2 and
with none), and set into a 640x480 frame the way the walkthroughs of benchmarks/synth.py set it —
square, on a random scene, at a given side — with the walkthroughs' camera effects added one at a
time (head tilt, sensor noise, light, MPEG-4) and all together, then cropped at the bare detector
box (what the engine does on video frames) and with the photo margin. Valence accuracy among the
faces found, and by true valence, so a shift between neutral and negative shows as such. Writes
camera.json to --out.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import defaultdict
from collections.abc import Iterable, Iterator
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.crops import crop_face
from app.pipeline.detect import make_detector
from app.pipeline.protocols import EmotionClassifier, FaceDetector
from app.pipeline.types import EMOTIONS, VALENCE_OF, FaceBox, Image
from benchmarks.accuracy import DEFAULT_FACES, OUT, held_out
from benchmarks.shared import HELDOUT_DEFAULT, use_heldout_models
from benchmarks.synth import Person, degrade_frame, load_people, paste_face, scene_background

SIZE = (640, 480)
CENTRE = (320, 220)
MARGINS = (0.0, 0.2)


class FrameMaker:
    """Each photo set into a frame: the same scenes, tilts and noise for every variant."""

    def __init__(self, people: list[Person], seed: int = 5) -> None:
        rng = np.random.default_rng(seed)
        self.people = people
        self.scenes = [scene_background(*SIZE, rng) for _ in range(8)]
        self.tilts = rng.normal(0, 12, len(people))

    def frames(self, side: int, *, tilt: bool = False, noise: bool = False, light: bool = False) -> Iterator[Image]:
        rng = np.random.default_rng(11)
        for i, p in enumerate(self.people):
            frame = self.scenes[i % len(self.scenes)].copy()
            face = cv2.resize(p.image, (side, side), interpolation=cv2.INTER_AREA)
            paste_face(frame, face, *CENTRE, float(self.tilts[i]) if tilt else 0.0)
            if noise or light:
                frame = degrade_frame(frame, rng, noise=6.0 if noise else 0.0, light=1.0 if light else 0.0)
            yield frame


def through_mpeg4(frames: Iterable[Image], fps: float = 15.0, hold: int = 3) -> Iterator[Image]:
    """The frames written to an MPEG-4 file (each held ``hold`` frames, as a robot lingers) and read
    back: the last frame of each hold, coded from the ones before it."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "camera.mp4"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, SIZE)
        for frame in frames:
            for _ in range(hold):
                writer.write(frame)
        writer.release()
        capture = cv2.VideoCapture(str(path))
        k = 0
        while True:
            ok, image = capture.read()
            if not ok:
                break
            if k % hold == hold - 1:
                yield image
            k += 1
        capture.release()


def _face_of(image: Image, boxes: list[FaceBox]) -> FaceBox:
    if image.shape[:2] != (SIZE[1], SIZE[0]):
        return max(boxes, key=lambda b: b.area)  # a photo: its biggest face
    return min(boxes, key=lambda b: abs(b.x + b.w / 2 - CENTRE[0]) + abs(b.y + b.h / 2 - CENTRE[1]))


def score(
    images: Iterable[Image], people: list[Person], detector: FaceDetector, classifier: EmotionClassifier
) -> dict[str, object]:
    """Valence accuracy among the faces found, per crop margin (and by true valence)."""
    crops: dict[float, list[Image]] = {m: [] for m in MARGINS}
    found, heights = [], []
    for i, image in enumerate(images):
        boxes = detector.detect(image)
        if not boxes:
            continue
        box = _face_of(image, boxes)
        for m in MARGINS:
            crops[m].append(crop_face(image, box, m))
        found.append(i)
        heights.append(box.h)
    out: dict[str, object] = {"found": len(found), "of": len(people), "median_face_px": float(np.median(heights))}
    for m in MARGINS:
        probs = np.concatenate([classifier.predict(crops[m][k : k + 16]) for k in range(0, len(found), 16)])
        right = [
            VALENCE_OF[EMOTIONS[int(np.argmax(p))]] is people[i].valence for p, i in zip(probs, found, strict=True)
        ]
        by_valence: dict[str, list[bool]] = defaultdict(list)
        for r, i in zip(right, found, strict=True):
            by_valence[str(people[i].valence)].append(r)
        out[f"margin {m:g}"] = {
            "valence_acc": round(float(np.mean(right)), 3),
            **{v: round(float(np.mean(rs)), 3) for v, rs in sorted(by_valence.items())},
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=Path, default=DEFAULT_FACES, help="faces-dev folder (labels.csv, images/)")
    parser.add_argument("--model", default=HELDOUT_DEFAULT, help="emotion model (default: the default's held-out twin)")
    parser.add_argument("--limit", type=int, default=None, help="read N held-out photos drawn at random (seed 7)")
    parser.add_argument("--out", type=Path, default=OUT, help="where camera.json goes")
    args = parser.parse_args()
    if not (args.faces / "labels.csv").is_file():
        parser.error(f"{args.faces}: no labels.csv here; give the faces-dev folder with --faces")
    use_heldout_models()
    config = PipelineConfig.for_method("default", model=args.model)
    detector = make_detector(replace(config, min_face_px=0))
    classifier = make_classifier(config.model)
    people = held_out(load_people(args.faces))
    if args.limit is not None and args.limit < len(people):
        keep = np.random.default_rng(7).choice(len(people), args.limit, replace=False)
        people = [people[i] for i in sorted(keep)]
    maker = FrameMaker(people)
    runs: dict[str, Iterable[Image]] = {"photo": (p.image for p in people)}
    for side in (250, 140, 80):
        runs[f"frame, photo side {side}"] = maker.frames(side)
        if side == 250:
            runs["  + head tilt"] = maker.frames(side, tilt=True)
            runs["  + sensor noise"] = maker.frames(side, noise=True)
            runs["  + light"] = maker.frames(side, light=True)
            runs["  + MPEG-4"] = through_mpeg4(maker.frames(side))
        runs[f"frame, photo side {side}, all effects"] = through_mpeg4(
            maker.frames(side, tilt=True, noise=True, light=True)
        )
    print(f"{len(people)} held-out photos read by {config.model}; valence right among the faces found")
    print(f"{'':<36} {'found':>9} {'face px':>8}   bare box (neg / neu / pos)     margin 0.2")
    report: dict[str, object] = {"model": config.model, "photos": len(people), "runs": {}}
    for name, images in runs.items():
        r = score(images, people, detector, classifier)
        report["runs"][name] = r  # type: ignore[index]
        bare, margin = r["margin 0"], r["margin 0.2"]
        assert isinstance(bare, dict) and isinstance(margin, dict)
        parts = " / ".join(f"{bare.get(v, float('nan')):.2f}" for v in ("negative", "neutral", "positive"))
        print(
            f"{name:<36} {r['found']:>4}/{r['of']:<4} {r['median_face_px']:>8.0f}   "
            f"{bare['valence_acc']:.1%} ({parts})   {margin['valence_acc']:.1%}",
            flush=True,
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "camera.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out / 'camera.json'}")


if __name__ == "__main__":
    main()
