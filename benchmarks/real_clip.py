"""A real clip of a person no model here was trained on, shrunk until her face is far away.

    python -m benchmarks.real_clip                                  # the default, margins 0 / 0.1 / 0.2
    python -m benchmarks.real_clip --scales 1 0.2 --margins 0 --models faceapi-ft+minixception-ft

`WolfgangLanger_Pexels.mp4` (../shared/data/videos, MIT via py-feat's test data): one woman, 472
frames at 23.98 fps, crying, then smiling. Its frames were labelled by eye from the frames
themselves: 1-144 negative (crying), 247-472 positive (smiling); 145-246 (a hand over her mouth,
looking up, then the smile forming) are left out as unclear. Each --scale shrinks every frame and
sets it in the middle of a grey 640x480 frame with a little sensor noise (MPEG-4), so the face
keeps its real surroundings (hair, shoulders, the wall behind) at every size: 1.0 gives a face of
about 300 px, 0.09 about 26 px. Each copy is analysed by the whole default method with each
--model and --margin (``frame_crop_margin``, the crop around a video frame's face box); scored:
labelled frames whose valence is right (a frame with no emotion is wrong), each half on its own.
One person, one clip: a check on real footage beside the synthetic walkthroughs, not a benchmark
of its own weight.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from app.pipeline.classify import make_classifier
from app.pipeline.config import PipelineConfig
from app.pipeline.detect import make_detector
from app.pipeline.run import analyze
from app.pipeline.sources import open_source
from app.pipeline.types import Valence
from benchmarks.shared import shared_dir

CLIP = "WolfgangLanger_Pexels.mp4"
#: the labels, by 1-based frame number (inclusive ranges); the frames between are unclear
LABELS: tuple[tuple[int, int, Valence], ...] = ((1, 144, "negative"), (247, 472, "positive"))


def truth(number: int) -> Valence | None:
    return next((v for first, last, v in LABELS if first <= number <= last), None)


def far_copy(source: Path, scale: float, out: Path) -> Path:
    """The clip with every frame shrunk by ``scale`` and set in a grey 640x480 frame."""
    cap = cv2.VideoCapture(str(source))
    fps = cap.get(cv2.CAP_PROP_FPS) or 24.0
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, (640, 480))
    rng = np.random.default_rng(0)
    try:
        while True:
            ok, image = cap.read()
            if not ok:
                break
            small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)[:480, :640]
            frame = np.full((480, 640, 3), 90, np.uint8)
            h, w = small.shape[:2]
            y0, x0 = (480 - h) // 2, (640 - w) // 2
            frame[y0 : y0 + h, x0 : x0 + w] = small
            writer.write(np.clip(frame + rng.normal(0, 3, frame.shape), 0, 255).astype(np.uint8))
    finally:
        cap.release()
        writer.release()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 0.5, 0.3, 0.2, 0.13, 0.09])
    parser.add_argument("--margins", type=float, nargs="+", default=[0.0, 0.1, 0.2])
    parser.add_argument("--models", nargs="+", default=[PipelineConfig().model])
    parser.add_argument("--out", type=Path, default=None, help="also write the figures as JSON here")
    args = parser.parse_args()
    source = shared_dir() / "data" / "videos" / CLIP
    if not source.is_file():
        raise SystemExit(f"{source}: not found (the shared data folder holds the real clips)")
    started = time.monotonic()
    base = PipelineConfig()
    detector = make_detector(base)
    rows = []
    print(f"{'scale':>5} {'face px':>7}  {'model':<40} {'margin':>6} {'right':>7} {'negative':>9} {'positive':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for scale in args.scales:
            path = far_copy(source, scale, Path(tmp) / f"far_{scale:g}.mp4")
            for model in args.models:
                classifier = make_classifier(model)
                for margin in args.margins:
                    config = replace(base, model=model, frame_crop_margin=margin)
                    frames = analyze(open_source(path), config, detector, classifier).frames
                    right = {"negative": [0, 0], "positive": [0, 0]}
                    heights = [max(f.box.h for f in fr.faces) for fr in frames if fr.faces]
                    for fr in frames:
                        label = truth(fr.number)
                        if label is not None:
                            right[label][1] += 1
                            right[label][0] += fr.emotion == label
                    share = sum(r[0] for r in right.values()) / sum(r[1] for r in right.values())
                    px = float(np.median(heights)) if heights else 0.0
                    rows.append(
                        {"scale": scale, "face_px": px, "model": model, "margin": margin, "right": share}
                        | {k: f"{a}/{n}" for k, (a, n) in right.items()}
                    )
                    print(
                        f"{scale:>5g} {px:>7.0f}  {model:<40} {margin:>6g} {share:>7.1%} "
                        f"{rows[-1]['negative']:>9} {rows[-1]['positive']:>9}",
                        flush=True,
                    )
    if args.out is not None:
        args.out.write_text(json.dumps({"clip": CLIP, "labels": LABELS, "rows": rows}, indent=1))
    print(f"{time.monotonic() - started:.0f} s")


if __name__ == "__main__":
    main()
