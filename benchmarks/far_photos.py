"""The crop margin on far faces cut from their own photo: held-out photos shrunk as a robot sees them.

    python -m benchmarks.far_photos                       # the default's twin, margins 0 / 0.1 / 0.2
    python -m benchmarks.far_photos --heights 24 48 --margins 0 0.2 --extra 300

The walkthroughs (benchmarks/synth.py) paste each person's photo as a tilted square over a
blurred scene, so a crop with a margin reaches past the photo into that scene. Here nothing is
pasted: each held-out photo (faces-dev's held-out people, and --extra of faces-extra's) has its
biggest YuNet face found on the photo as it is, then the whole photo is shrunk until that face is
--heights px high, blurred a little, given sensor noise and compressed (JPEG, quality 60), and the
face is cut at the shrunk box grown by each --margin, clipped at the photo's edge. These photos are
tight face crops (YuNet's box spans about their whole height), so a margin adds the photo's sides
and little else: this separates "a margin costs" from "a margin that reaches a pasted scene costs",
it does not show a face's real surroundings. Every crop is read by --model; 7-class and valence
accuracy by height and margin, and by source.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.classify import make_classifier
from app.pipeline.crops import crop_face
from app.pipeline.types import EMOTIONS, FaceBox, Image
from app.training.data import Sample, read_folder, read_image
from benchmarks.faces import LandmarkDetector, predict, scores_of
from benchmarks.finetune import held_out_folders
from benchmarks.shared import HELDOUT_DEFAULT, faces_dev, use_heldout_models

OUT = Path(__file__).resolve().parents[1] / "benchmarks" / "out"


def far(photo: Image, box: FaceBox, height: int, rng: np.random.Generator) -> tuple[Image, FaceBox]:
    """The photo shrunk until the face is ``height`` px high, as a camera far away would see it."""
    s = height / box.h
    size = (max(1, round(photo.shape[1] * s)), max(1, round(photo.shape[0] * s)))
    small = cv2.resize(photo, size, interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), 0.6)
    small = np.clip(small + rng.normal(0, 3, small.shape), 0, 255).astype(np.uint8)
    ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 60])
    if ok:
        small = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)
    return small, FaceBox(box.x * s, box.y * s, box.w * s, box.h * s, box.score)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=HELDOUT_DEFAULT)
    parser.add_argument("--heights", type=int, nargs="+", default=[24, 32, 48, 72, 110])
    parser.add_argument("--margins", type=float, nargs="+", default=[0.0, 0.1, 0.2])
    parser.add_argument("--extra", type=int, default=500, help="held-out faces-extra photos to add (0: none)")
    parser.add_argument("--faces", type=Path, default=faces_dev())
    parser.add_argument("--out", type=Path, default=OUT / "far_photos.json")
    args = parser.parse_args()
    use_heldout_models()
    started = time.monotonic()
    extra_dir = args.faces.parent / "faces-extra"
    with tempfile.TemporaryDirectory() as tmp:
        _, test, test_extra = held_out_folders(
            args.faces, Path(tmp), extra_dir if args.extra and (extra_dir / "labels.csv").is_file() else None
        )
        sources: dict[str, list[Sample]] = {"faces-dev": read_folder(test).samples}
        if test_extra is not None:
            pool = read_folder(test_extra).samples
            pick = np.random.default_rng(0).permutation(len(pool))[: args.extra]
            sources["faces-extra"] = [pool[i] for i in sorted(pick)]
        detector = LandmarkDetector()
        photos: list[tuple[str, str, Image, FaceBox]] = []
        for source, samples in sources.items():
            for s in samples:
                image = read_image(s.path)
                found = detector.detect(image) if image is not None else []
                if found:  # a photo whose face is not found has no box to shrink
                    biggest = max(found, key=lambda f: f.box.w * f.box.h).box
                    photos.append((source, s.label, image, biggest))
    classifier = make_classifier(args.model)
    counts = {k: sum(p[0] == k for p in photos) for k in sources}
    print(f"{args.model}: {len(photos)} photos with a face ({counts}); 7-class / valence", flush=True)
    results: dict[str, dict[str, dict[str, float]]] = {}
    header = f"{'height':>6} {'margin':>6}" + "".join(f"{k:>18}" for k in [*sources, "all"])
    print(header)
    for height in args.heights:
        rng = np.random.default_rng(height)
        shrunk = [far(image, box, height, rng) for _, _, image, box in photos]
        for margin in args.margins:
            crops = [crop_face(small, box, margin) for small, box in shrunk]
            probs = predict(classifier, crops, flip=False)
            row: dict[str, dict[str, float]] = {}
            for part in [*sources, "all"]:
                idx = [i for i, p in enumerate(photos) if part in ("all", p[0])]
                row[part] = scores_of([photos[i][1] for i in idx], probs[idx])
            results[f"{height}px margin {margin:g}"] = row
            cells = "".join(f"{row[k]['acc7']:>9.1%} / {row[k]['valence']:.1%}" for k in [*sources, "all"])
            print(f"{height:>6} {margin:>6g}{cells}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"model": args.model, "photos": counts, "labels": list(EMOTIONS), "results": results}
    args.out.write_text(json.dumps(doc | {"seconds": round(time.monotonic() - started)}, indent=1))
    print(f"wrote {args.out} ({time.monotonic() - started:.0f} s)")


if __name__ == "__main__":
    main()
